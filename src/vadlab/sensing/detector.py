"""Real-time LVEDP detection from the LV pressure signal (paper §II.B, steps 1-9).

One implementation, usable two ways:

* compiled: :func:`detector_arrays` builds ``(params, state)`` float64 arrays and the
  numba kernels :func:`detector_reset` / :func:`detector_step` push one sample at a
  time.  The closed-loop engine calls them from inside its own compiled loop.
* streaming: :class:`LVEDPDetector` wraps the same arrays and kernels for users with a
  live sensor (``push`` one sample, ``process`` a block, ``gaps`` for dropouts).

The algorithm (paper §II.B; search the code for "step N"):

1. FLVP: causal Butterworth low-pass of the LVP (pass 5 Hz, stop 20 Hz at 200 Hz),
   designed with ``scipy.signal.buttord`` + ``butter(output='sos')``; run sample by
   sample as a direct-form-II-transposed SOS cascade, state initialised from the first
   sample with ``sosfilt_zi`` scaling (no start-up transient).
2. SFLVP: slope of FLVP, first difference x fs (mmHg/s).
3. Beat period: time between the SFLVP peaks (max dP/dt) of consecutive beats; used for
   the refractory period, the cycle time-out and the "gap longer than a beat" rule.
4. MSFLVP: mean of SFLVP over the last ``slope_window_s`` (50 ms: the paper's 10 samples at
   200 Hz).
5. Step-5 condition, ``SFLVP >= alpha * MSFLVP`` (the slope is at least alpha times its
   own running mean, i.e. the slope is rising).  The paper prints
   ``FLVP >= alpha * MSFLVP``; that literal reading is available as ``step5="pressure"``.
6. TH = beta x mean of the ``top_n`` highest SFLVP values (15 at 200 Hz: as many samples as
   ``top_window_s`` = 75 ms holds) from the start of the previous cardiac cycle to now;
   condition ``SFLVP >= TH``.
7. The first sample (once armed) meeting 5 and 6 together: LVEDP detection time.
8. From the detection time, walk back along SFLVP to the closest local minimum (the
   point just before the contraction starts): LVEDP actual time.
9. LVEDP = FLVP at the LVEDP actual time.

Every window, filter and threshold is set in seconds (or Hz, mmHg/s) and converted to samples
at the recording's rate ``fs``, so the detector works at any rate from 100 Hz to 10 kHz with
the same behaviour; at 200 Hz the sample counts are the paper's (10, 15, 60).

Everything uses fixed-size arrays sized from the settings (ring buffers, two sorted
top-N arrays), so memory does not grow with the number of samples pushed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from importlib import resources
from typing import NamedTuple

import numpy as np
import scipy.signal

from vadlab._jit import jit
from vadlab.errors import InputError

__all__ = [
    "DET_P_STATE_SIZE",
    "DET_OUT_DETECTION_INDEX",
    "DET_OUT_LVEDP_INDEX",
    "DET_OUT_LVEDP",
    "DET_N_SAMPLES",
    "DET_N_GAPS",
    "DET_N_GAPS_CLOSED",
    "DET_N_SKIPPED",
    "DET_N_DETECTIONS",
    "DET_N_SUPPRESSED",
    "DET_N_RESETS",
    "DET_GAP_RUN",
    "DET_GAP_START",
    "DET_OUT_GAP_START",
    "DET_OUT_GAP_LENGTH",
    "DET_PERIOD",
    "DET_FLVP",
    "DET_SFLVP",
    "DET_MSFLVP",
    "DET_TH",
    "detector_trace",
    "Detection",
    "DetectionMatch",
    "DetectorSettings",
    "Gap",
    "LVEDPDetector",
    "default_detector_settings",
    "design_filter",
    "detect_array",
    "detector_arrays",
    "detector_reset",
    "detector_run",
    "detector_step",
    "match_detections",
]

# --------------------------------------------------------------------------------------
# State layout (float64 array).  Fixed header first; variable-size blocks after it, at
# offsets stored in ``params``.  The DET_* names are public (plain ints, usable as
# globals in other numba functions); _S_* are private.
# --------------------------------------------------------------------------------------
DET_OUT_DETECTION_INDEX = 0  # sample index (since reset) of the last LVEDP detection time
DET_OUT_LVEDP_INDEX = 1  # sample index of the last LVEDP actual time (step 8)
DET_OUT_LVEDP = 2  # last LVEDP, mmHg (step 9)
DET_N_SAMPLES = 3  # samples pushed since reset (valid + NaN); index of the next sample
DET_N_GAPS = 4  # NaN runs started since reset
DET_N_GAPS_CLOSED = 5  # NaN runs that have ended (a valid sample followed)
DET_N_SKIPPED = 6  # NaN / inf samples skipped since reset
DET_N_DETECTIONS = 7  # LVEDP detections returned (step_fn returned True)
DET_N_SUPPRESSED = 8  # upstrokes found whose step-8 search could not be trusted
DET_N_RESETS = 9  # beat-state resets caused by gaps longer than a beat
DET_GAP_RUN = 10  # length (samples) of the NaN run in progress, 0 if none
DET_GAP_START = 11  # start index of the NaN run in progress
DET_OUT_GAP_START = 12  # start index of the last closed NaN run
DET_OUT_GAP_LENGTH = 13  # length (samples) of the last closed NaN run
DET_PERIOD = 14  # current beat period estimate, samples (0 = none yet)
DET_FLVP = 15  # FLVP of the last valid sample, mmHg (step 1)
DET_SFLVP = 16  # SFLVP of the last valid sample, mmHg/s (step 2)
DET_MSFLVP = 17  # MSFLVP of the last valid sample, mmHg/s (step 4)
DET_TH = 18  # adaptive threshold TH, mmHg/s (step 6); inf while undefined
_S_HAVE_FILTER = 19  # 1 once the filter was initialised from a valid sample
_S_VALID_FROM = 20  # index of the first sample of the current contiguous valid run
_S_LAST_DET = 21  # index of the last upstroke (detection or suppressed), -1 if none
_S_ARMED = 22  # 1 when a detection may happen
_S_ENABLE_AT = 23  # detections disabled before this index (warm-up / settle blanking)
_S_NPREV = 24  # values held in the previous-cycle top-N array
_S_NCUR = 25  # values held in the current-cycle top-N array
_S_CYCLE_START = 26  # index where the current cycle window began
_S_PEAK_TRACK = 27  # 1 while the SFLVP peak of the current beat is being tracked
_S_PEAK_VAL = 28
_S_PEAK_IDX = 29
_S_LAST_PEAK_IDX = 30  # index of the previous beat's SFLVP peak, -1 if none
_S_HEADER = 31

# params layout
_P_FS = 0
_P_ALPHA = 1
_P_BETA = 2
_P_SLOPE_WIN = 3
_P_TOPN = 4
_P_HIST = 5  # ring-buffer length (search-back window + 1)
_P_REFR_FRAC = 6
_P_REFR_MIN = 7  # samples
_P_REFR_MAX = 8  # samples
_P_DEFAULT_PERIOD = 9  # samples
_P_MIN_PERIOD = 10  # samples
_P_MAX_PERIOD = 11  # samples
_P_WARMUP = 12  # samples
_P_WARMUP_PERIODS = 13
_P_SETTLE = 14  # samples
_P_MIN_TH = 15  # mmHg/s
_P_CYCLE_TIMEOUT = 16  # periods
_P_STEP5_MODE = 17  # 0 slope, 1 pressure
_P_GAP_PERIODS = 18
_P_NSEC = 19
_P_S_FILT = 20  # state offset: filter state (2 per section)
_P_S_HF = 21  # state offset: FLVP ring buffer
_P_S_HS = 22  # state offset: SFLVP ring buffer
_P_S_TOPP = 23  # state offset: previous-cycle top-N (descending)
_P_S_TOPC = 24  # state offset: current-cycle top-N (descending)
_P_S_SIZE = 25  # state length
DET_P_STATE_SIZE = _P_S_SIZE  # params entry holding the state length (public: callers size
                              # state arrays that carry more than the detector's own state)
_P_SOS = 26  # 6 coefficients per section, then 2 zi values per section
_PARAMS_HEADER = 26

_STEP5_MODES = {"slope": 0.0, "pressure": 1.0}

_MAX_ABS_MMHG = 1.0e6
"""Samples with ``|p| > 1e6 mmHg`` (no physical pressure) are treated like NaN dropouts."""

MAX_FS = 10_000.0
"""Highest sampling rate accepted, Hz (the ring buffers hold ``search_back_s * fs`` samples;
implanted pressure sensors sample at 1 kHz or less)."""


def samples_in(seconds: float, fs: float) -> int:
    """Samples that a window of ``seconds`` holds at ``fs`` (rounded half up, at least 1)."""
    return max(1, int(math.floor(seconds * fs + 0.5)))


# --------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------
def _num(name: str, value, *, lo=None, hi=None, lo_open=False, hi_open=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{name}: must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        op = ">" if lo_open else ">="
        raise InputError(f"{name}: must be {op} {lo}, got {value!r}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        op = "<" if hi_open else "<="
        raise InputError(f"{name}: must be {op} {hi}, got {value!r}")
    return v


@dataclasses.dataclass(frozen=True)
class DetectorSettings:
    """Settings of the real-time LVEDP detector (paper §II.B).

    Parameters
    ----------
    alpha : float
        Step-5 scaling factor.  With ``step5="slope"`` (default) the condition is
        ``SFLVP >= alpha * MSFLVP`` (dimensionless, typically ~1); with
        ``step5="pressure"`` it is the literal ``FLVP >= alpha * MSFLVP`` (alpha in s).
    beta : float
        Step-6 scaling factor: TH = beta x mean of the ``top_n`` highest SFLVP values
        from the previous cardiac cycle to now.  0 < beta <= 1.
    fs : float
        Sampling rate, Hz (paper: 200).
    pass_hz, stop_hz : float
        Step-1 Butterworth pass and stop frequencies, Hz (paper: 5 and 20).
    pass_ripple_db, stop_atten_db : float
        Pass-band ripple and stop-band attenuation given to ``scipy.signal.buttord``
        (not stated in the paper).  The defaults, 1 dB and 12 dB, give a 2nd-order
        Butterworth (about 7 Hz at -3 dB), chosen by ``vadlab tune-detector`` on the LVAD
        patient's training cohort (``vadlab.workflows.detector_tuning``; provenance in
        ``data/detector.toml``); 3 dB / 12 dB, chosen on Table I's patient, give a 1st-order
        filter with its -3 dB point at 5 Hz; 1 dB and 40 dB a 4th-order one.
    slope_window_s : float
        Step-4 running-mean window, s (paper: 10 samples at 200 Hz = 0.05 s); the
        :attr:`slope_window` in samples is ``round(slope_window_s * fs)``.
    top_window_s : float
        Step-6: the number of highest slope values averaged, :attr:`top_n`, is the number
        of samples this duration holds (paper: 15 at 200 Hz = 0.075 s), so TH averages the
        same part of the upstroke at any rate.
    search_back_s : float
        Step-8 search limit: how far back from the detection time the local minimum of
        SFLVP is looked for, s (0.3 s = 60 samples at 200 Hz; ring-buffer length - 1 =
        :attr:`search_back_samples`).  Must be >= ``slope_window_s``.
    refractory_fraction : float
        After an upstroke, detection stays disabled for this fraction of the beat
        period (step 3), clipped to [``refractory_min_s``, ``refractory_max_s``], and
        until SFLVP has fallen below TH again.
    refractory_min_s, refractory_max_s : float
        Bounds of the refractory period, s.
    default_period_s : float
        Beat period assumed until step 3 has measured one, s.
    min_period_s, max_period_s : float
        Plausible beat periods; step-3 measurements outside are ignored.
    warmup_s : float
        After a (re)start with no known beat period, detection is disabled for this
        long so TH (step 6) is built from at least one full beat.
    warmup_periods : float
        After a reset caused by a long gap, with a known beat period P, the warm-up is
        ``min(warmup_s, settle_s + warmup_periods * P)``: one full beat of settled
        data builds TH.
    settle_s : float
        After any gap the filter restarts from the next valid sample; for this long
        detection is blanked, slopes are not used for TH, and the step-8 point may not
        lie in this interval.
    min_threshold : float
        Floor on TH, mmHg/s (keeps a flat or pulseless signal from being "detected").
    cycle_timeout_periods : float
        If no upstroke was found for this many beat periods, the step-6 window is
        rolled anyway, so TH follows a heart whose contractions became weaker.
    gap_periods : float
        A NaN gap longer than this many beat periods resets the beat state.
    step5 : {"slope", "pressure"}
        Reading of paper step 5 (see ``alpha``).
    """

    alpha: float
    beta: float
    fs: float = 200.0
    pass_hz: float = 5.0
    stop_hz: float = 20.0
    pass_ripple_db: float = 1.0
    stop_atten_db: float = 12.0
    slope_window_s: float = 0.05
    top_window_s: float = 0.075
    search_back_s: float = 0.3
    refractory_fraction: float = 0.4
    refractory_min_s: float = 0.15
    refractory_max_s: float = 0.6
    default_period_s: float = 1.0
    min_period_s: float = 0.25
    max_period_s: float = 2.5
    warmup_s: float = 1.5
    warmup_periods: float = 1.0
    settle_s: float = 0.1
    min_threshold: float = 20.0
    cycle_timeout_periods: float = 1.5
    gap_periods: float = 1.0
    step5: str = "slope"

    def __post_init__(self) -> None:
        _num("alpha", self.alpha)
        _num("beta", self.beta, lo=0.0, lo_open=True, hi=1.0)
        fs = _num("fs", self.fs, lo=0.0, lo_open=True, hi=MAX_FS)
        p = _num("pass_hz", self.pass_hz, lo=0.0, lo_open=True)
        s = _num("stop_hz", self.stop_hz, lo=0.0, lo_open=True)
        if s <= p:
            raise InputError(f"stop_hz: must be > pass_hz ({self.pass_hz}), got {self.stop_hz!r}")
        if s >= fs / 2.0:
            raise InputError(f"stop_hz: must be below the Nyquist frequency fs/2 = {fs / 2.0}, got {self.stop_hz!r}")
        gp = _num("pass_ripple_db", self.pass_ripple_db, lo=0.0, lo_open=True)
        _num("stop_atten_db", self.stop_atten_db, lo=gp, lo_open=True)
        sw = _num("slope_window_s", self.slope_window_s, lo=0.0, lo_open=True, hi=1.0)
        _num("top_window_s", self.top_window_s, lo=0.0, lo_open=True, hi=1.0)
        sb = _num("search_back_s", self.search_back_s, lo=sw, hi=2.0)
        if self.search_back_samples < 2:
            raise InputError(f"search_back_s: must hold at least 2 samples at {fs:g} Hz, got {sb!r}")
        _num("refractory_fraction", self.refractory_fraction, lo=0.0, lo_open=True, hi=1.0, hi_open=True)
        rmin = _num("refractory_min_s", self.refractory_min_s, lo=0.0, lo_open=True)
        _num("refractory_max_s", self.refractory_max_s, lo=rmin)
        pmin = _num("min_period_s", self.min_period_s, lo=0.0, lo_open=True)
        _num("max_period_s", self.max_period_s, lo=pmin, lo_open=True)
        _num("default_period_s", self.default_period_s, lo=pmin, hi=self.max_period_s)
        _num("warmup_s", self.warmup_s, lo=0.0)
        _num("warmup_periods", self.warmup_periods, lo=0.0, lo_open=True)
        _num("settle_s", self.settle_s, lo=0.0)
        _num("min_threshold", self.min_threshold, lo=0.0)
        _num("cycle_timeout_periods", self.cycle_timeout_periods, lo=1.0)
        _num("gap_periods", self.gap_periods, lo=0.0, lo_open=True)
        if self.step5 not in _STEP5_MODES:
            raise InputError(f"step5: must be one of {sorted(_STEP5_MODES)}, got {self.step5!r}")
        if self.settle_s >= self.search_back_s:
            raise InputError(
                f"settle_s: must be shorter than search_back_s = {self.search_back_s:g} s, got {self.settle_s!r}"
            )
        try:
            design_filter(self)
        except ValueError as exc:  # pragma: no cover - defensive; ranges above make it valid
            raise InputError(f"pass_hz: filter design failed ({exc})") from None

    @property
    def slope_window(self) -> int:
        """int: step-4 window in samples at ``fs`` (10 at 200 Hz)."""
        return samples_in(self.slope_window_s, self.fs)

    @property
    def top_n(self) -> int:
        """int: step-6 number of highest slopes averaged at ``fs`` (15 at 200 Hz)."""
        return samples_in(self.top_window_s, self.fs)

    @property
    def search_back_samples(self) -> int:
        """int: step-8 search limit in samples at ``fs`` (60 at 200 Hz)."""
        return samples_in(self.search_back_s, self.fs)

    def replace(self, **changes) -> "DetectorSettings":
        """Return a copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            Field names and new values.

        Returns
        -------
        DetectorSettings
        """
        return dataclasses.replace(self, **changes)


def design_filter(settings: DetectorSettings) -> np.ndarray:
    """Design the step-1 Butterworth low-pass (paper §II.B step 1).

    Parameters
    ----------
    settings : DetectorSettings
        Uses ``fs``, ``pass_hz``, ``stop_hz``, ``pass_ripple_db``, ``stop_atten_db``.

    Returns
    -------
    numpy.ndarray
        Second-order sections, shape ``(n_sections, 6)``, as ``scipy.signal.sosfilt``
        takes them: ``buttord`` picks the order and natural frequency, ``butter``
        designs the filter.
    """
    order, wn = scipy.signal.buttord(
        settings.pass_hz, settings.stop_hz, settings.pass_ripple_db, settings.stop_atten_db, fs=settings.fs
    )
    return np.ascontiguousarray(scipy.signal.butter(order, wn, btype="low", output="sos", fs=settings.fs))


_DATA_PACKAGE = "vadlab"
_DATA_DIR = "data"
_DATA_FILE = "detector.toml"


@functools.lru_cache(maxsize=1)
def default_detector_settings() -> DetectorSettings:
    """Detector settings with the packaged default ``alpha`` and ``beta``.

    Reads ``vadlab/data/detector.toml`` (keys ``alpha``, ``beta`` and a
    ``[provenance]`` table) through ``importlib.resources``.

    Returns
    -------
    DetectorSettings
        ``DetectorSettings(alpha, beta)`` with every other field at its default.

    Raises
    ------
    InputError
        If the data file lacks ``alpha`` or ``beta`` or they are invalid.
    """
    text = resources.files(_DATA_PACKAGE).joinpath(_DATA_DIR).joinpath(_DATA_FILE).read_text(encoding="utf-8")
    data = tomllib.loads(text)
    for key in ("alpha", "beta"):
        if key not in data:
            raise InputError(f"{key}: missing from {_DATA_FILE}")
    return DetectorSettings(alpha=data["alpha"], beta=data["beta"])


def detector_arrays(settings: DetectorSettings) -> tuple[np.ndarray, np.ndarray]:
    """Build the ``(params, state)`` arrays of the compiled detector.

    Parameters
    ----------
    settings : DetectorSettings
        Detector settings (validated on construction).

    Returns
    -------
    params : numpy.ndarray
        float64 1-D, read-only in the kernels: scalar settings converted to samples,
        the step-1 SOS coefficients and ``sosfilt_zi``, and the state-block offsets.
    state : numpy.ndarray
        float64 1-D, freshly reset (:func:`detector_reset`).  Its length depends only
        on the settings, never on how many samples are pushed.
    """
    if not isinstance(settings, DetectorSettings):
        raise InputError(f"settings: expected DetectorSettings, got {type(settings).__name__}")
    sos = design_filter(settings)
    zi = scipy.signal.sosfilt_zi(sos)  # (n_sections, 2), steady state for a unit input
    nsec = sos.shape[0]
    fs = settings.fs
    hist = settings.search_back_samples + 1
    topn = settings.top_n

    params = np.zeros(_PARAMS_HEADER + 8 * nsec, dtype=np.float64)
    params[_P_FS] = fs
    params[_P_ALPHA] = settings.alpha
    params[_P_BETA] = settings.beta
    params[_P_SLOPE_WIN] = settings.slope_window
    params[_P_TOPN] = topn
    params[_P_HIST] = hist
    params[_P_REFR_FRAC] = settings.refractory_fraction
    params[_P_REFR_MIN] = round(settings.refractory_min_s * fs)
    params[_P_REFR_MAX] = round(settings.refractory_max_s * fs)
    params[_P_DEFAULT_PERIOD] = round(settings.default_period_s * fs)
    params[_P_MIN_PERIOD] = round(settings.min_period_s * fs)
    params[_P_MAX_PERIOD] = round(settings.max_period_s * fs)
    params[_P_WARMUP] = round(settings.warmup_s * fs)
    params[_P_WARMUP_PERIODS] = settings.warmup_periods
    params[_P_SETTLE] = round(settings.settle_s * fs)
    params[_P_MIN_TH] = settings.min_threshold
    params[_P_CYCLE_TIMEOUT] = settings.cycle_timeout_periods
    params[_P_STEP5_MODE] = _STEP5_MODES[settings.step5]
    params[_P_GAP_PERIODS] = settings.gap_periods
    params[_P_NSEC] = nsec
    s_filt = _S_HEADER
    s_hf = s_filt + 2 * nsec
    s_hs = s_hf + hist
    s_topp = s_hs + hist
    s_topc = s_topp + topn
    size = s_topc + topn
    params[_P_S_FILT] = s_filt
    params[_P_S_HF] = s_hf
    params[_P_S_HS] = s_hs
    params[_P_S_TOPP] = s_topp
    params[_P_S_TOPC] = s_topc
    params[_P_S_SIZE] = size
    params[_P_SOS : _P_SOS + 6 * nsec] = sos.ravel()
    params[_P_SOS + 6 * nsec : _P_SOS + 8 * nsec] = zi.ravel()

    state = np.zeros(size, dtype=np.float64)
    detector_reset(params, state)
    return params, state


# --------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------
@jit
def _update_threshold(params, state) -> None:
    """Step 6: TH = beta * mean of the top-N of (previous cycle U current cycle)."""
    topn = int(params[_P_TOPN])
    op = int(params[_P_S_TOPP])
    oc = int(params[_P_S_TOPC])
    npv = int(state[_S_NPREV])
    ncu = int(state[_S_NCUR])
    i = 0
    j = 0
    k = 0
    acc = 0.0
    # merge two descending arrays, take the first top_n
    while k < topn and (i < npv or j < ncu):
        if j >= ncu or (i < npv and state[op + i] >= state[oc + j]):
            acc += state[op + i]
            i += 1
        else:
            acc += state[oc + j]
            j += 1
        k += 1
    if k == 0:
        state[DET_TH] = np.inf
    else:
        th = params[_P_BETA] * acc / k
        mth = params[_P_MIN_TH]
        state[DET_TH] = th if th > mth else mth


@jit
def _roll_cycle(params, state, n: float) -> None:
    """Start a new cardiac-cycle window for step 6: current top-N becomes previous."""
    topn = int(params[_P_TOPN])
    op = int(params[_P_S_TOPP])
    oc = int(params[_P_S_TOPC])
    ncu = int(state[_S_NCUR])
    for i in range(ncu):
        state[op + i] = state[oc + i]
    state[_S_NPREV] = ncu
    state[_S_NCUR] = 0.0
    for i in range(topn):
        state[oc + i] = 0.0
    state[_S_CYCLE_START] = n
    _update_threshold(params, state)


@jit
def _reset_beat_state(params, state, n: float) -> None:
    """Clear thresholds, top-N, refractory and peak tracking (keeps counters, period)."""
    topn = int(params[_P_TOPN])
    op = int(params[_P_S_TOPP])
    oc = int(params[_P_S_TOPC])
    for i in range(topn):
        state[op + i] = 0.0
        state[oc + i] = 0.0
    state[_S_NPREV] = 0.0
    state[_S_NCUR] = 0.0
    state[DET_TH] = np.inf
    state[_S_CYCLE_START] = n
    state[_S_LAST_DET] = -1.0
    state[_S_ARMED] = 0.0
    state[_S_PEAK_TRACK] = 0.0
    state[_S_PEAK_VAL] = 0.0
    state[_S_PEAK_IDX] = -1.0
    state[_S_LAST_PEAK_IDX] = -1.0
    state[_S_HAVE_FILTER] = 0.0


@jit
def detector_reset(params, state) -> None:
    """Reset the detector state to "no sample seen yet".

    Parameters
    ----------
    params : numpy.ndarray
        From :func:`detector_arrays`.
    state : numpy.ndarray
        State array to reset in place (all counters, buffers and outputs cleared;
        outputs set to NaN / -1).

    Returns
    -------
    None
    """
    for i in range(state.shape[0]):
        state[i] = 0.0
    state[DET_OUT_DETECTION_INDEX] = -1.0
    state[DET_OUT_LVEDP_INDEX] = -1.0
    state[DET_OUT_LVEDP] = np.nan
    state[DET_OUT_GAP_START] = -1.0
    state[DET_GAP_START] = -1.0
    state[DET_FLVP] = np.nan
    state[DET_SFLVP] = np.nan
    state[DET_MSFLVP] = np.nan
    _reset_beat_state(params, state, 0.0)
    state[_S_ENABLE_AT] = params[_P_WARMUP]


@jit
def detector_step(params, state, sample: float) -> bool:
    """Push one LV pressure sample through the detector (paper §II.B steps 1-9).

    Parameters
    ----------
    params : numpy.ndarray
        From :func:`detector_arrays` (not modified).
    state : numpy.ndarray
        Detector state, updated in place.
    sample : float
        LV pressure, mmHg.  NaN or +-inf marks a sensor dropout: the sample is
        skipped (no filter update) but counted in time.

    Returns
    -------
    bool
        True when a beat's LVEDP was detected at this sample; then
        ``state[DET_OUT_DETECTION_INDEX]`` and ``state[DET_OUT_LVEDP_INDEX]`` hold the
        detection and LVEDP sample indices (counted from the first sample pushed
        since reset, as floats) and ``state[DET_OUT_LVEDP]`` the LVEDP in mmHg
        (always finite).  Counters: ``DET_N_GAPS``, ``DET_N_GAPS_CLOSED``,
        ``DET_N_SKIPPED``, ``DET_N_DETECTIONS``, ``DET_N_SUPPRESSED``,
        ``DET_N_RESETS``; the last closed gap is at ``DET_OUT_GAP_START`` /
        ``DET_OUT_GAP_LENGTH``.
    """
    n = state[DET_N_SAMPLES]
    state[DET_N_SAMPLES] = n + 1.0

    # ---- sensor dropout: NaN / inf samples are skipped, time keeps counting --------
    if not (abs(sample) <= _MAX_ABS_MMHG):  # NaN, +-inf, absurd values (no fastmath)
        if state[DET_GAP_RUN] == 0.0:
            state[DET_GAP_START] = n
            state[DET_N_GAPS] += 1.0
        state[DET_GAP_RUN] += 1.0
        state[DET_N_SKIPPED] += 1.0
        return False

    period = state[DET_PERIOD]
    per = period if period > 0.0 else params[_P_DEFAULT_PERIOD]

    run = state[DET_GAP_RUN]
    if run > 0.0:  # first valid sample after a gap
        state[DET_OUT_GAP_START] = state[DET_GAP_START]
        state[DET_OUT_GAP_LENGTH] = run
        state[DET_N_GAPS_CLOSED] += 1.0
        state[DET_GAP_RUN] = 0.0
        state[DET_GAP_START] = -1.0
        if run > params[_P_GAP_PERIODS] * per:
            # gap longer than a beat: reset the beat state, warm up again
            _reset_beat_state(params, state, n)
            state[DET_N_RESETS] += 1.0
            if period > 0.0:
                w = params[_P_SETTLE] + params[_P_WARMUP_PERIODS] * period
                if w > params[_P_WARMUP]:
                    w = params[_P_WARMUP]
            else:
                w = params[_P_WARMUP]
            state[_S_ENABLE_AT] = n + math.floor(w)
        else:
            # short gap: keep thresholds, restart the filter, blank while it settles
            blank = n + params[_P_SETTLE]
            if blank > state[_S_ENABLE_AT]:
                state[_S_ENABLE_AT] = blank
        state[_S_HAVE_FILTER] = 0.0

    nsec = int(params[_P_NSEC])
    ofilt = int(params[_P_S_FILT])
    if state[_S_HAVE_FILTER] == 0.0:
        # paper §II.B step 1: initialise the filter at steady state for this sample
        ozi = _P_SOS + 6 * nsec
        for s in range(nsec):
            state[ofilt + 2 * s] = params[ozi + 2 * s] * sample
            state[ofilt + 2 * s + 1] = params[ozi + 2 * s + 1] * sample
        state[DET_FLVP] = sample
        state[_S_VALID_FROM] = n
        state[_S_HAVE_FILTER] = 1.0

    # ---- paper §II.B step 1: causal Butterworth low-pass (SOS, DF-II transposed) ----
    y = sample
    for s in range(nsec):
        c = _P_SOS + 6 * s
        z = ofilt + 2 * s
        x = y
        y = params[c] * x + state[z]
        state[z] = params[c + 1] * x - params[c + 4] * y + state[z + 1]
        state[z + 1] = params[c + 2] * x - params[c + 5] * y
    flvp = y

    # ---- step 2: slope of FLVP (mmHg/s) --------------------------------------------
    slope = (flvp - state[DET_FLVP]) * params[_P_FS]
    state[DET_FLVP] = flvp

    hist = int(params[_P_HIST])
    ohf = int(params[_P_S_HF])
    ohs = int(params[_P_S_HS])
    ni = int(n)
    pos = ni % hist
    state[ohf + pos] = flvp
    state[ohs + pos] = slope

    valid_from = state[_S_VALID_FROM]
    nvalid = ni - int(valid_from) + 1

    # ---- step 4: MSFLVP, mean of the last slope_window slopes ----------------------
    win = int(params[_P_SLOPE_WIN])
    if nvalid < win:
        win = nvalid
    acc = 0.0
    p = pos
    for _ in range(win):
        acc += state[ohs + p]
        p -= 1
        if p < 0:
            p += hist
    msflvp = acc / win
    state[DET_SFLVP] = slope
    state[DET_MSFLVP] = msflvp

    # ---- step 6 bookkeeping: cycle window and top-N of SFLVP ------------------------
    if n - state[_S_CYCLE_START] >= params[_P_CYCLE_TIMEOUT] * per:
        _roll_cycle(params, state, n)
    settled = n >= valid_from + params[_P_SETTLE]
    if settled:
        topn = int(params[_P_TOPN])
        oc = int(params[_P_S_TOPC])
        ncu = int(state[_S_NCUR])
        if ncu < topn or slope > state[oc + ncu - 1]:
            # insertion into the descending top-N array (drops the smallest when full)
            k = ncu if ncu < topn else topn - 1
            while k > 0 and state[oc + k - 1] < slope:
                state[oc + k] = state[oc + k - 1]
                k -= 1
            state[oc + k] = slope
            if ncu < topn:
                state[_S_NCUR] = ncu + 1
            _update_threshold(params, state)
    th = state[DET_TH]

    # ---- step 3: track the SFLVP peak after each upstroke -> beat period -----------
    last_det = state[_S_LAST_DET]
    refr = params[_P_REFR_FRAC] * per
    if refr < params[_P_REFR_MIN]:
        refr = params[_P_REFR_MIN]
    elif refr > params[_P_REFR_MAX]:
        refr = params[_P_REFR_MAX]
    if state[_S_PEAK_TRACK] != 0.0:
        if slope > state[_S_PEAK_VAL]:
            state[_S_PEAK_VAL] = slope
            state[_S_PEAK_IDX] = n
        if n - last_det >= refr:
            last_peak = state[_S_LAST_PEAK_IDX]
            peak = state[_S_PEAK_IDX]
            if last_peak >= 0.0:
                d = peak - last_peak
                if d >= params[_P_MIN_PERIOD] and d <= params[_P_MAX_PERIOD]:
                    state[DET_PERIOD] = d
            state[_S_LAST_PEAK_IDX] = peak
            state[_S_PEAK_TRACK] = 0.0

    # ---- arming: after warm-up / refractory, once the slope is below TH -------------
    if state[_S_ARMED] == 0.0:
        if (
            n >= state[_S_ENABLE_AT]
            and (last_det < 0.0 or n - last_det >= refr)
            and slope < th
        ):
            state[_S_ARMED] = 1.0
        return False

    # ---- steps 5-7: first sample meeting both conditions = detection time ----------
    if slope < th:
        return False
    if params[_P_STEP5_MODE] == 0.0:
        cond5 = slope >= params[_P_ALPHA] * msflvp  # interpretation: slope vs its mean
    else:
        cond5 = flvp >= params[_P_ALPHA] * msflvp  # literal reading of the paper
    if not cond5:
        return False

    # an upstroke: start a new cardiac cycle (refractory, step-3 peak, step-6 window)
    state[_S_ARMED] = 0.0
    state[_S_LAST_DET] = n
    state[_S_PEAK_TRACK] = 1.0
    state[_S_PEAK_VAL] = slope
    state[_S_PEAK_IDX] = n
    _roll_cycle(params, state, n)

    # ---- step 8: walk back to the closest local minimum of SFLVP -------------------
    lo = ni - (hist - 1)
    vf = int(valid_from)
    if lo < vf:
        lo = vf
    j = ni
    pj = pos
    while j > lo:
        pm = pj - 1
        if pm < 0:
            pm += hist
        if state[ohs + pm] < state[ohs + pj]:
            j -= 1
            pj = pm
        else:
            break
    if j <= lo or j < valid_from + params[_P_SETTLE]:
        # no local minimum inside trusted data (buffer limit, gap or filter restart)
        state[DET_N_SUPPRESSED] += 1.0
        return False

    # ---- step 9: LVEDP = FLVP at the LVEDP actual time -----------------------------
    lvedp = state[ohf + pj]
    if not (lvedp - lvedp == 0.0):  # pragma: no cover - cannot happen with finite input
        state[DET_N_SUPPRESSED] += 1.0
        return False
    state[DET_OUT_DETECTION_INDEX] = n
    state[DET_OUT_LVEDP_INDEX] = float(j)
    state[DET_OUT_LVEDP] = lvedp
    state[DET_N_DETECTIONS] += 1.0
    return True


@jit
def detector_run(params, state, samples, out_det, out_gaps):
    """Push a block of samples; collect detections and closed gaps (compiled batch).

    Parameters
    ----------
    params, state : numpy.ndarray
        From :func:`detector_arrays`; ``state`` is updated in place.
    samples : numpy.ndarray
        float64 1-D LV pressure samples (NaN/inf = dropout).
    out_det : numpy.ndarray
        float64 ``(m, 3)`` output: detection index, LVEDP index, LVEDP (mmHg).
    out_gaps : numpy.ndarray
        float64 ``(k, 2)`` output: start index and length (samples) of gaps that
        closed inside this block.

    Returns
    -------
    (int, int)
        Rows written to ``out_det`` and ``out_gaps``.  Writing stops silently at
        their capacity (size them with :func:`_block_capacity`).
    """
    nd = 0
    ng = 0
    md = out_det.shape[0]
    mg = out_gaps.shape[0]
    for i in range(samples.shape[0]):
        closed = state[DET_N_GAPS_CLOSED]
        if detector_step(params, state, samples[i]):
            if nd < md:
                out_det[nd, 0] = state[DET_OUT_DETECTION_INDEX]
                out_det[nd, 1] = state[DET_OUT_LVEDP_INDEX]
                out_det[nd, 2] = state[DET_OUT_LVEDP]
                nd += 1
        if state[DET_N_GAPS_CLOSED] != closed and ng < mg:
            out_gaps[ng, 0] = state[DET_OUT_GAP_START]
            out_gaps[ng, 1] = state[DET_OUT_GAP_LENGTH]
            ng += 1
    return nd, ng


@jit
def _trace_run(params, state, samples, out):
    for i in range(samples.shape[0]):
        before = state[DET_N_SKIPPED]
        hit = detector_step(params, state, samples[i])
        if state[DET_N_SKIPPED] != before:
            out[i, 0] = np.nan
            out[i, 1] = np.nan
            out[i, 2] = np.nan
        else:
            out[i, 0] = state[DET_FLVP]
            out[i, 1] = state[DET_SFLVP]
            out[i, 2] = state[DET_MSFLVP]
        out[i, 3] = state[DET_TH]
        out[i, 4] = 1.0 if hit else 0.0
        out[i, 5] = state[DET_OUT_LVEDP_INDEX] if hit else -1.0


def detector_trace(samples, settings: DetectorSettings | None = None) -> dict[str, np.ndarray]:
    """Run a fresh detector and keep its internal signals (for plots like Fig. 3).

    Parameters
    ----------
    samples : array_like
        1-D LV pressure, mmHg (NaN/inf = dropout).
    settings : DetectorSettings, optional
        Default :func:`default_detector_settings`.

    Returns
    -------
    dict of numpy.ndarray
        Per sample: ``"flvp"`` (mmHg), ``"sflvp"`` and ``"msflvp"`` (mmHg/s; NaN at
        dropouts), ``"th"`` (mmHg/s, inf while undefined), ``"detected"`` (bool) and
        ``"lvedp_index"`` (step-8 sample index where detected, else -1).
    """
    if settings is None:
        settings = default_detector_settings()
    x = np.ascontiguousarray(samples, dtype=np.float64)
    if x.ndim != 1:
        raise InputError(f"samples: expected a 1-D array, got shape {x.shape}")
    params, state = detector_arrays(settings)
    out = np.empty((x.shape[0], 6))
    _trace_run(params, state, x, out)
    return {
        "flvp": out[:, 0].copy(),
        "sflvp": out[:, 1].copy(),
        "msflvp": out[:, 2].copy(),
        "th": out[:, 3].copy(),
        "detected": out[:, 4] != 0.0,
        "lvedp_index": out[:, 5].astype(np.int64),
    }


def _block_capacity(params: np.ndarray, n: int) -> tuple[int, int]:
    """Upper bounds on detections and closed gaps within ``n`` samples."""
    refr_min = max(1, int(params[_P_REFR_MIN]))
    return n // refr_min + 2, n // 2 + 2


# --------------------------------------------------------------------------------------
# Streaming API
# --------------------------------------------------------------------------------------
class Detection(NamedTuple):
    """One detected beat.

    Attributes
    ----------
    detection_time_s : float
        LVEDP detection time (paper step 7), s.
    lvedp_time_s : float
        LVEDP actual time (paper step 8), s.
    lvedp_mmHg : float
        LVEDP (paper step 9), mmHg.
    """

    detection_time_s: float
    lvedp_time_s: float
    lvedp_mmHg: float


class Gap(NamedTuple):
    """A run of NaN/inf samples (sensor dropout).

    Attributes
    ----------
    start_time_s : float
        Time of the first missing sample, s.
    duration_s : float
        Number of missing samples / fs, s.
    """

    start_time_s: float
    duration_s: float


_BLOCK = 1 << 16


class LVEDPDetector:
    """Streaming LVEDP detector for live sensors (wraps the compiled kernels).

    Parameters
    ----------
    settings : DetectorSettings, optional
        Detector settings; default :func:`default_detector_settings`.
    start_time_s : float, optional
        Time of the first sample pushed (added to every reported time), s.

    Examples
    --------
    >>> det = LVEDPDetector()                              # doctest: +SKIP
    >>> for p in sensor:                                   # doctest: +SKIP
    ...     d = det.push(p)
    ...     if d is not None:
    ...         controller.update(d.lvedp_mmHg)
    """

    __slots__ = ("_settings", "_params", "_state", "_t0", "_fs", "_gaps", "_closed", "_step")

    def __init__(self, settings: DetectorSettings | None = None, *, start_time_s: float = 0.0) -> None:
        if settings is None:
            settings = default_detector_settings()
        if not isinstance(settings, DetectorSettings):
            raise InputError(f"settings: expected DetectorSettings, got {type(settings).__name__}")
        self._settings = settings
        self._params, self._state = detector_arrays(settings)
        self._t0 = _num("start_time_s", start_time_s)
        self._fs = settings.fs
        self._gaps: list[Gap] = []
        self._closed = 0.0
        self._step = detector_step

    @property
    def settings(self) -> DetectorSettings:
        """DetectorSettings: the settings in use."""
        return self._settings

    @property
    def params(self) -> np.ndarray:
        """numpy.ndarray: the kernel parameter array (do not modify)."""
        return self._params

    @property
    def state(self) -> np.ndarray:
        """numpy.ndarray: the kernel state array (constant size)."""
        return self._state

    def reset(self) -> None:
        """Forget all samples: counters, gaps, thresholds and filter state.

        Returns
        -------
        None
        """
        detector_reset(self._params, self._state)
        self._gaps = []
        self._closed = 0.0

    def _detection(self) -> Detection:
        st = self._state
        return Detection(
            self._t0 + float(st[DET_OUT_DETECTION_INDEX]) / self._fs,
            self._t0 + float(st[DET_OUT_LVEDP_INDEX]) / self._fs,
            float(st[DET_OUT_LVEDP]),
        )

    def push(self, sample) -> Detection | None:
        """Push one sample.

        Parameters
        ----------
        sample : float or None
            LV pressure, mmHg.  NaN, +-inf or None mark a dropout.

        Returns
        -------
        Detection or None
            The beat whose LVEDP was detected at this sample, else None.

        Raises
        ------
        InputError
            If ``sample`` is not a number (and not None).
        """
        if isinstance(sample, (bool, np.bool_, str, bytes)):
            raise InputError(f"sample: expected a number (mmHg) or NaN, got {sample!r}")
        try:
            x = float(sample) if sample is not None else math.nan
        except (TypeError, ValueError):
            raise InputError(f"sample: expected a number (mmHg) or NaN, got {sample!r}") from None
        st = self._state
        hit = self._step(self._params, st, x)
        if st[DET_N_GAPS_CLOSED] != self._closed:
            self._closed = st[DET_N_GAPS_CLOSED]
            self._gaps.append(
                Gap(self._t0 + float(st[DET_OUT_GAP_START]) / self._fs, float(st[DET_OUT_GAP_LENGTH]) / self._fs)
            )
        if hit:
            return self._detection()
        return None

    def process(self, samples) -> list[Detection]:
        """Push a block of samples (compiled loop over the same kernel).

        Parameters
        ----------
        samples : array_like
            1-D LV pressure samples, mmHg (NaN/inf = dropout).

        Returns
        -------
        list of Detection
            Beats detected within this block, in time order.
        """
        try:
            x = np.ascontiguousarray(samples, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError("samples: expected a 1-D array of numbers (mmHg)") from None
        if x.ndim != 1:
            raise InputError(f"samples: expected a 1-D array, got shape {x.shape}")
        out: list[Detection] = []
        t0, fs = self._t0, self._fs
        for start in range(0, x.shape[0], _BLOCK):
            block = x[start : start + _BLOCK]
            md, mg = _block_capacity(self._params, block.shape[0])
            dets = np.empty((md, 3))
            gaps = np.empty((mg, 2))
            nd, ng = detector_run(self._params, self._state, block, dets, gaps)
            for k in range(nd):
                out.append(Detection(t0 + float(dets[k, 0]) / fs, t0 + float(dets[k, 1]) / fs, float(dets[k, 2])))
            for k in range(ng):
                self._gaps.append(Gap(t0 + float(gaps[k, 0]) / fs, float(gaps[k, 1]) / fs))
        self._closed = self._state[DET_N_GAPS_CLOSED]
        return out

    @property
    def gaps(self) -> list[Gap]:
        """list of Gap: dropouts seen since reset (a gap still open is included)."""
        out = list(self._gaps)
        st = self._state
        if st[DET_GAP_RUN] > 0:
            out.append(Gap(self._t0 + float(st[DET_GAP_START]) / self._fs, float(st[DET_GAP_RUN]) / self._fs))
        return out

    @property
    def samples_pushed(self) -> int:
        """int: samples pushed since reset (valid and missing)."""
        return int(self._state[DET_N_SAMPLES])

    @property
    def samples_skipped(self) -> int:
        """int: NaN/inf samples skipped since reset."""
        return int(self._state[DET_N_SKIPPED])

    @property
    def suppressed(self) -> int:
        """int: upstrokes found whose LVEDP could not be trusted (after gaps)."""
        return int(self._state[DET_N_SUPPRESSED])

    @property
    def beat_period_s(self) -> float | None:
        """float or None: current beat-period estimate (paper step 3), s."""
        p = self._state[DET_PERIOD]
        return float(p) / self._fs if p > 0 else None


def detect_array(samples, settings: DetectorSettings | None = None, *, start_time_s: float = 0.0) -> list[Detection]:
    """Run a fresh detector over a whole signal.

    Parameters
    ----------
    samples : array_like
        1-D LV pressure, mmHg, sampled at ``settings.fs`` (NaN/inf = dropout).
    settings : DetectorSettings, optional
        Default :func:`default_detector_settings`.
    start_time_s : float, optional
        Time of the first sample, s.

    Returns
    -------
    list of Detection
    """
    return LVEDPDetector(settings, start_time_s=start_time_s).process(samples)


# --------------------------------------------------------------------------------------
# Evaluation against ground truth (paper §III.A, Table IV, eq. (1))
# --------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DetectionMatch:
    """Detections matched beat by beat to known end-diastolic points.

    Attributes
    ----------
    error_mmHg : numpy.ndarray
        Per true beat: detected LVEDP - true LVEDP, mmHg (NaN where missed).
    latency_ms : numpy.ndarray
        Per true beat: detection time - true end-diastolic time, ms (NaN where missed).
        This is eq. (1)'s difference with "actual time" = the ground-truth time.
    internal_latency_ms : numpy.ndarray
        Per true beat: detection time - the detector's own LVEDP actual time (step 8),
        ms (NaN where missed).  Eq. (1) with "actual time" read as step 8's output,
        the latency Fig. 3 of the paper draws.
    detection_index : numpy.ndarray
        Per true beat: index of the matched detection, -1 where missed.
    false_index : numpy.ndarray
        Indices of detections matched to no true beat.
    n_missed : int
        True beats with no detection.
    n_false : int
        Detections matched to no true beat.
    """

    error_mmHg: np.ndarray
    latency_ms: np.ndarray
    internal_latency_ms: np.ndarray
    detection_index: np.ndarray
    false_index: np.ndarray
    n_missed: int
    n_false: int

    @property
    def n_true(self) -> int:
        """int: number of true beats."""
        return int(self.detection_index.shape[0])

    @property
    def n_matched(self) -> int:
        """int: true beats with a matched detection."""
        return self.n_true - self.n_missed

    @property
    def mean_abs_error_mmHg(self) -> float:
        """float: mean |error| over matched beats (paper Table IV "accuracy"), NaN if none."""
        e = self.error_mmHg[np.isfinite(self.error_mmHg)]
        return float(np.mean(np.abs(e))) if e.size else math.nan


def _detections_array(detections) -> np.ndarray:
    if isinstance(detections, np.ndarray):
        arr = np.asarray(detections, dtype=np.float64)
        if arr.size == 0:
            return np.empty((0, 3))
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise InputError(f"detections: expected shape (n, 3), got {arr.shape}")
        return arr
    rows = [tuple(d) for d in detections]
    if not rows:
        return np.empty((0, 3))
    try:
        arr = np.array(rows, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("detections: expected Detection tuples or an (n, 3) array") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError("detections: each entry needs detection_time_s, lvedp_time_s, lvedp_mmHg")
    return arr


def match_detections(detections, true_times_s, true_values, tolerance_s: float = 0.3) -> DetectionMatch:
    """Match detections to true end-diastolic points, beat by beat.

    Parameters
    ----------
    detections : sequence of Detection or numpy.ndarray
        Detector output, or an ``(n, 3)`` array of (detection_time_s, lvedp_time_s,
        lvedp_mmHg), in time order.
    true_times_s : array_like
        True end-diastolic times (onset of contraction), s, increasing.
    true_values : array_like
        True LVEDP at those times (noise-free LV pressure), mmHg.
    tolerance_s : float, optional
        A detection belongs to true beat ``i`` when its *detection time* lies in
        ``[true_times_s[i], true_times_s[i] + tolerance_s]`` (a real-time detector
        cannot detect a beat before it starts).  Keep it below the shortest beat
        period.  Default 0.3 s.

    Returns
    -------
    DetectionMatch
        Per-beat error (mmHg), latency (ms, eq. (1) against the true time and against
        the detector's step-8 time), missed and false counts.

    Raises
    ------
    InputError
        If the arrays have mismatched lengths, are not finite or not ordered, or
        ``tolerance_s`` is not positive.
    """
    tol = _num("tolerance_s", tolerance_s, lo=0.0, lo_open=True)
    det = _detections_array(detections)
    try:
        tt = np.asarray(true_times_s, dtype=np.float64).ravel()
        tv = np.asarray(true_values, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise InputError("true_times_s: expected arrays of numbers") from None
    if tt.shape != tv.shape:
        raise InputError(f"true_values: length {tv.size} differs from true_times_s length {tt.size}")
    if not np.all(np.isfinite(tt)):
        raise InputError("true_times_s: must be finite")
    if tt.size > 1 and np.any(np.diff(tt) <= 0):
        raise InputError("true_times_s: must be strictly increasing")
    if not np.all(np.isfinite(det)):
        raise InputError("detections: must be finite")
    dtime = det[:, 0]
    if dtime.size > 1 and np.any(np.diff(dtime) < 0):
        raise InputError("detections: must be in time order")

    n = tt.size
    err = np.full(n, np.nan)
    lat = np.full(n, np.nan)
    ilat = np.full(n, np.nan)
    idx = np.full(n, -1, dtype=np.int64)
    used = np.zeros(dtime.size, dtype=bool)
    k = 0
    for i in range(n):
        # first unused detection with detection time in [t_i, t_i + tol]
        k = int(np.searchsorted(dtime, tt[i], side="left"))
        while k < dtime.size and used[k]:
            k += 1
        if k < dtime.size and dtime[k] <= tt[i] + tol:
            used[k] = True
            idx[i] = k
            err[i] = det[k, 2] - tv[i]
            lat[i] = (dtime[k] - tt[i]) * 1000.0
            ilat[i] = (dtime[k] - det[k, 1]) * 1000.0
    false_idx = np.nonzero(~used)[0]
    n_missed = int(np.sum(idx < 0))
    return DetectionMatch(err, lat, ilat, idx, false_idx, n_missed, int(false_idx.size))
