"""``write_clinical_preset``: the fitted values go into ``--out`` in one write, from the base
preset's text, which stays as it was (calibrate --method clinical wrote ``--out`` twice: a
copy before the fit, then the fitted file)."""

from vadlab.workflows.calibrate import _data_preset_path
from vadlab.workflows.calibrate_clinical import (
    ClinicalCalibration,
    ClinicalSpec,
    write_clinical_preset,
)


def _result(values):
    return ClinicalCalibration(values=values, objective=0.25, terms={}, evaluations=3,
                               message="converged", wall_s=1.0, spec=ClinicalSpec.load())


def test_fitted_values_written_from_the_template_which_is_left_alone(tmp_path):
    spec = ClinicalSpec.load()
    template = tmp_path / "base.toml"
    base_text = _data_preset_path(spec.base_preset).read_text(encoding="utf-8")
    template.write_text(base_text, encoding="utf-8")
    name = next(iter(spec.why)) if spec.why else "Vtotal"
    out = tmp_path / "fitted.toml"
    path = write_clinical_preset(_result({name: 1.2345}), out, command="vadlab calibrate",
                                 template=template)
    assert path == out
    assert template.read_text(encoding="utf-8") == base_text
    text = out.read_text(encoding="utf-8")
    assert f"{name} = {{ value = 1.2345," in text
    assert "# calibration record: objective 0.25 after 3 evaluations (converged)" in text
    assert text.count("# calibration record") == 1
