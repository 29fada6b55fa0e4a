"""Time- and frequency-domain features of a force signal, as in the seed paper's Tables I-II.

Estimators (documented because the paper does not state its own):

- ``max``, ``min``, ``mean`` [N] of the samples; ``std`` [N] is the population standard
  deviation (``ddof=0``);
- ``skew`` [-] is the sample skewness ``m3 / m2**1.5`` (``scipy.stats.skew``, ``bias=True``);
- ``kurtosis`` [-] is the **excess (Fisher) kurtosis** ``m4 / m2**2 - 3``
  (``scipy.stats.kurtosis``, ``fisher=True, bias=True``): 0 for a normal distribution, -1.5
  for a sine, -2 for a square wave. The paper's press, push and vibrate values are negative,
  so its table uses the excess kurtosis too;
- the **amplitude spectrum**: the window-weighted mean is removed (so the windowed record
  has no DC component), a Hann window is applied and the record is zero-padded (``pad``
  times, to a power of two) before the rFFT. ``resolution`` [Hz] is the raw spectral
  resolution ``rate / n`` of the record (zero padding interpolates the spectrum, it does
  not sharpen it);
- ``peak`` [Hz] is the largest rFFT peak above 0 Hz, refined by parabolic interpolation of
  the magnitude (what ``frequency`` was before it became the fundamental);
- ``frequency`` [Hz] is the **fundamental** frequency, found on the amplitude spectrum
  (below);
- ``periodicity`` [-] is the normalized autocorrelation of the record at the fundamental
  period (below).

Fundamental. The largest peak of a periodic force need not be its fundamental: a 1 Hz
strike with a rebound (two bumps per period) or a 1 Hz sine plus a larger 3 Hz one peak at
a harmonic. The fundamental is taken as the frequency ``f0`` that

1. has a spectral peak of its own (a local maximum) at least :data:`FUNDAMENTAL_RATIO` of
   the largest peak's amplitude and :data:`NOISE_RATIO` times the noise floor (the median
   amplitude of the spectrum), and is at least 2 raw resolutions above 0 Hz (inside the
   Hann main lobe of DC a peak is not resolved);
2. has the largest peak as its ``h``-th harmonic, ``1 <= h <=`` :data:`HARMONICS`, within
   ``HARMONIC_TOLERANCE * resolution * (1 + h)`` (the error of a refined peak, carried to
   the ``h``-th multiple), at most ``f0 / 4`` (so neighbouring harmonics never share a
   window);
3. explains, among those candidates, the most spectral power: the sum of the squared
   amplitudes of the peaks (as in 1.) that lie on its harmonics (a harmonic sum over the
   resolved peaks); the lowest candidate wins a tie.

Its value is its own peak refined by parabolic interpolation, so a clean sine reads as
precisely as the largest peak does. Why this way: a candidate must carry real energy at
itself (condition 1), so a pure sine can never read half its frequency (the classic
subharmonic error of harmonic-sum and autocorrelation methods, which score ``f/2`` by the
energy at ``f`` alone), and a window sidelobe (Hann: -31.5 dB, 2.7 %) or a noise peak
(for white noise an amplitude 6 times the median has a probability of about 1e-11 per
bin) cannot pose as one. Among true candidates a fundamental explains all the power of its
multiples plus its own, so the harmonic sum (condition 3) prefers it to any multiple, and
a weak unrelated low-frequency peak that happens to lie under the largest peak explains
less than the real fundamental does. A missing fundamental (a periodic signal with no
energy at its fundamental, e.g. an amplitude-modulated vibration, whose sidebands lie at
``f +- f_env``) is not reconstructed: the answer is the lowest harmonic with energy, for a
modulated vibration its carrier. Without any candidate but the largest peak (e.g. noise)
the fundamental is the largest peak.

Periodicity. ``periodicity`` is the Pearson correlation of the record with itself one
fundamental period later (each segment's mean removed, the sums pooled over segments,
parabolic interpolation between whole-sample lags): 1 for a record that repeats itself
exactly, about 0 for noise (within a few ``1 / sqrt(n)``), ``SNR / (1 + SNR)`` for a
periodic signal in white noise, so below :data:`PERIODICITY_MIN` = 0.5 the periodic part
carries less of the variance than the rest. It is 0 when no segment spans more than one
fundamental period (no evidence).

Segments. ``mask`` (True where a sample counts, e.g. while a vibration module is on)
evaluates only the contiguous runs of True samples (:func:`segments`), never splicing them
end to end (splicing puts phase jumps at the seams, which shift and smear the spectrum: a
7.49 Hz sine in 4 s bursts with 1 s gaps reads 7.61 Hz spliced, 7.490 Hz by segments).
The moments are those of the pooled samples (their order does not matter). The spectrum
is the length-weighted mean of each segment's power spectrum (each segment: its own
window-weighted mean removed, its own Hann window, zero-padded to one common ``nfft`` set
by the longest segment), and the amplitude reported is its square root, so a sine of
amplitude A still reads about A. The peak and the fundamental are found on that averaged
spectrum; ``resolution`` is ``rate / n_w`` with ``n_w = sum(n_i**2) / sum(n_i)`` the
length-weighted mean segment length (the segment lengths the averaged spectrum is made
of). Runs shorter than ``min_segment`` samples are dropped from both the moments and the
spectrum.

The biased moment estimators are the numpy/scipy defaults; on records of a few thousand
samples they differ from the unbiased ones by well under 1 %.

A record whose fundamental has fewer than :data:`MIN_CYCLES` cycles per resolution
(``cycles = frequency / resolution``: cycles in the record, or in a length-weighted mean
segment) gets a :class:`FeatureWarning` (a ``UserWarning``), not an error: the number is
returned, but it is not resolved. So does a record whose periodicity is below
:data:`PERIODICITY_MIN` (no periodicity stands out of the noise). Bad input (empty, NaN,
fewer than :data:`MIN_SAMPLES` samples, a constant signal, a time vector that is not
increasing, a mask of another length or without a long enough run) raises
:class:`~massage_opt.errors.InvalidInput`. A non-uniform but increasing time vector is
resampled onto a uniform grid at its median rate (linear interpolation) and the result says
so (``resampled=True``); a mask is carried onto that grid, a grid sample counting only
where both of the samples it is interpolated from count.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import asdict, dataclass
from types import MappingProxyType

import numpy as np

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput

logger = logging.getLogger(__name__)

FEATURE_NAMES: tuple[str, ...] = ("max", "min", "mean", "std", "skew", "kurtosis", "frequency")
FEATURE_UNITS = MappingProxyType(
    {
        "max": "N",
        "min": "N",
        "mean": "N",
        "std": "N",
        "skew": "-",
        "kurtosis": "-",
        "frequency": "Hz",
    }
)

#: Fewer cycles of the fundamental than this per resolution triggers a FeatureWarning.
MIN_CYCLES = 3.0
#: Fewer samples than this is not a signal.
MIN_SAMPLES = 8
#: Largest zero-padded FFT length (longer records are transformed unpadded).
MAX_NFFT = 1 << 22
#: Relative spread of the sample intervals above which a time vector is resampled.
UNIFORM_TOLERANCE = 1e-3
#: Highest harmonic number at which the largest peak is looked for above a fundamental.
HARMONICS = 10
#: A fundamental's own peak has at least this fraction of the largest peak's amplitude [-].
FUNDAMENTAL_RATIO = 0.1
#: ... and at least this many times the noise floor (median amplitude of the spectrum) [-].
NOISE_RATIO = 6.0
#: Frequency error of a refined peak, in raw resolutions ``rate / n`` [-].
HARMONIC_TOLERANCE = 0.25
#: A periodicity below this triggers a FeatureWarning (no periodicity stands out) [-].
PERIODICITY_MIN = 0.5


class FeatureWarning(UserWarning):
    """A feature was computed but is not trustworthy (e.g. too few cycles in the record)."""


@dataclass(frozen=True)
class Spectrum:
    """One-sided amplitude spectrum of a force record (or the mean over its segments).

    Attributes:
        frequency: Frequencies of the (zero-padded) rFFT bins [Hz].
        amplitude: Amplitude of each bin [N], scaled so a sine of amplitude A reads about A
            (with segments: the square root of the length-weighted mean power).
        resolution: Raw resolution ``rate / n`` of the record [Hz] (with segments: ``n``
            is the length-weighted mean segment length).
        rate: Sample rate [Hz].
        peak: Largest peak, refined by parabolic interpolation [Hz].
        fundamental: Fundamental frequency (module docstring) [Hz].
        segments: Number of contiguous segments averaged [-].
    """

    frequency: np.ndarray
    amplitude: np.ndarray
    resolution: float
    rate: float
    peak: float
    fundamental: float
    segments: int = 1


@dataclass(frozen=True)
class FeatureRow:
    """The seven features of a force record, as the seed paper's tables give them.

    Attributes:
        max: Largest force [N].
        min: Smallest force [N].
        mean: Mean force [N].
        std: Population standard deviation [N].
        skew: Skewness [-].
        kurtosis: Excess (Fisher) kurtosis [-].
        frequency: Fundamental frequency [Hz].
    """

    max: float
    min: float
    mean: float
    std: float
    skew: float
    kurtosis: float
    frequency: float

    def row(self) -> dict[str, float]:
        """The seven table features as ``{name: value}`` in :data:`FEATURE_NAMES` order."""
        return {name: float(getattr(self, name)) for name in FEATURE_NAMES}


@dataclass(frozen=True)
class Features(FeatureRow):
    """Features of a force record (see the module docstring for the estimators): the seven
    of :class:`FeatureRow` and how they were found.

    Attributes:
        resolution: Raw spectral resolution ``rate / n`` [Hz] (with segments: ``n`` is the
            length-weighted mean segment length).
        duration: Duration of the samples evaluated ``n / rate`` [s].
        n: Number of samples evaluated (after resampling, if any; pooled over segments).
        rate: Sample rate [Hz].
        cycles: ``frequency / resolution``: cycles of the fundamental in the record (with
            segments: in a length-weighted mean segment) [-].
        peak: Largest spectral peak [Hz] (the former ``frequency``).
        periodicity: Normalized autocorrelation at the fundamental period [-], 1 for an
            exactly periodic record, about 0 for noise.
        resampled: True when a non-uniform time vector was resampled.
        segments: Number of contiguous segments evaluated [-].
    """

    resolution: float
    duration: float
    n: int
    rate: float
    cycles: float
    peak: float
    periodicity: float
    resampled: bool = False
    segments: int = 1

    def to_dict(self) -> dict[str, float | int | bool]:
        """All fields as a JSON-serializable dict."""
        return {
            k: (v if isinstance(v, (bool, int)) else float(v)) for k, v in asdict(self).items()
        }


def segments(mask: np.ndarray, min_length: int = 1) -> list[slice]:
    """Contiguous runs of True in a boolean mask.

    Args:
        mask: Boolean mask, shape (n,) (0/1 numbers are accepted as booleans).
        min_length: Runs shorter than this many samples are dropped (>= 1).

    Returns:
        One ``slice(start, stop)`` per run, in order; empty if the mask has no (long
        enough) run.

    Raises:
        InvalidInput: a mask that is not 1-D boolean, or a ``min_length`` below 1.
    """
    m = _mask_array(mask)
    if isinstance(min_length, bool) or not isinstance(min_length, (int, np.integer)):
        raise InvalidInput("min_length", min_length, "an integer >= 1 [samples]")
    if min_length < 1:
        raise InvalidInput("min_length", min_length, "an integer >= 1 [samples]")
    # The edges of the padded mask alternate: a run starts, then stops.
    edges = np.flatnonzero(np.diff(np.r_[0, m.astype(np.int8), 0]))
    return [
        slice(int(a), int(b))
        for a, b in zip(edges[0::2], edges[1::2], strict=True)
        if b - a >= min_length
    ]


def features(
    force: np.ndarray,
    rate: float | None = None,
    *,
    t: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    pad: int = 8,
    min_segment: int = MIN_SAMPLES,
) -> Features:
    """Compute the features of a force record, or of the contiguous segments of a mask.

    Args:
        force: Force samples [N], shape (n,).
        rate: Sample rate [Hz] of a uniformly sampled record. Give either ``rate`` or ``t``.
        t: Sample times [s], shape (n,), strictly increasing; a non-uniform vector is
            resampled onto a uniform grid at its median rate.
        mask: Boolean mask, shape (n,): only its contiguous runs of True samples are
            evaluated, each as a segment of its own (module docstring). None: the whole
            record.
        pad: Zero-padding factor of the spectrum (>= 1).
        min_segment: Runs of the mask shorter than this many samples are dropped (>= 1).

    Returns:
        The :class:`Features`; kurtosis is the excess (Fisher) kurtosis, ``frequency`` the
        fundamental, ``peak`` the largest spectral peak.

    Raises:
        InvalidInput: empty/short/NaN/constant force, bad rate, a time vector that is not
            strictly increasing or of another length, a mask of another length or with no
            run of ``min_segment`` samples.

    Warns:
        FeatureWarning: when the fundamental has fewer than :data:`MIN_CYCLES` cycles per
            resolution, or the periodicity is below :data:`PERIODICITY_MIN`.
    """
    x, rate, resampled, parts = _prepare(force, rate, t, mask, min_segment)
    pooled = np.concatenate([x[s] for s in parts]) if len(parts) > 1 else x[parts[0]]
    std = float(np.std(pooled))
    if std <= 1e-12 * max(1.0, float(np.max(np.abs(pooled)))):
        raise InvalidInput(
            "force",
            "a constant signal",
            "a varying force: skew, kurtosis and frequency are undefined for a constant",
        )
    spec = _spectrum(x, rate, parts, pad)
    f0 = spec.fundamental
    cycles = f0 / spec.resolution
    periodicity = _periodicity(x, parts, rate / f0)
    where = "per segment" if len(parts) > 1 else "in the record"
    if cycles < MIN_CYCLES:
        warnings.warn(
            f"the record holds only {cycles:.2f} cycles {where} of its fundamental "
            f"{f0:.3g} Hz (resolution {spec.resolution:.3g} Hz); record at least "
            f"{MIN_CYCLES:g} cycles for a resolved frequency",
            FeatureWarning,
            stacklevel=2,
        )
    if periodicity < PERIODICITY_MIN:
        warnings.warn(
            f"no periodicity stands out of the noise: the record correlates {periodicity:.2f} "
            f"with itself one fundamental period (1/{f0:.3g} Hz) later, below "
            f"{PERIODICITY_MIN:g} (its periodic part carries less of the variance than the "
            f"rest); the frequency may be a noise peak: low-pass filter the force or check "
            f"the sensor",
            FeatureWarning,
            stacklevel=2,
        )
    skew, kurtosis = shape_moments(pooled)
    return Features(
        max=float(np.max(pooled)),
        min=float(np.min(pooled)),
        mean=float(np.mean(pooled)),
        std=std,
        skew=skew,
        kurtosis=kurtosis,
        frequency=f0,
        resolution=spec.resolution,
        duration=pooled.size / rate,
        n=int(pooled.size),
        rate=rate,
        cycles=float(cycles),
        peak=spec.peak,
        periodicity=periodicity,
        resampled=resampled,
        segments=len(parts),
    )


def spectrum(
    force: np.ndarray,
    rate: float | None = None,
    *,
    t: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    pad: int = 8,
    min_segment: int = MIN_SAMPLES,
) -> Spectrum:
    """Amplitude spectrum of a force record (mean removed, Hann window, zero-padded rFFT),
    or the length-weighted mean over the contiguous segments of a mask.

    Args: as :func:`features`.

    Returns:
        The :class:`Spectrum` with its largest peak and its fundamental [Hz].

    Raises:
        InvalidInput: as :func:`features` (a constant force gives a zero spectrum, not an
            error).
    """
    x, rate, _, parts = _prepare(force, rate, t, mask, min_segment)
    return _spectrum(x, rate, parts, pad)


def _spectrum(x: np.ndarray, rate: float, parts: list[slice], pad: int) -> Spectrum:
    if isinstance(pad, bool) or not isinstance(pad, (int, np.integer)) or pad < 1:
        raise InvalidInput("pad", pad, "an integer >= 1")
    lengths = np.array([s.stop - s.start for s in parts], dtype=float)
    longest = int(lengths.max())
    # One grid for every segment: the longest sets nfft. Zero padding only interpolates
    # the spectrum: cap it for very long records (memory).
    nfft = max(
        1 << int(np.ceil(np.log2(longest))),
        min(1 << int(np.ceil(np.log2(longest * pad))), MAX_NFFT),
    )
    power = np.zeros(nfft // 2 + 1)
    for s, n in zip(parts, lengths, strict=True):
        seg = x[s]
        window = np.hanning(seg.size + 2)[1:-1]  # no zero end points: every sample counts
        # Removing the window-weighted mean leaves no DC in the windowed segment, so the
        # lowest bins hold only real low-frequency content, not the leakage of the mean.
        centred = seg - np.sum(window * seg) / np.sum(window)
        amp = np.abs(np.fft.rfft(centred * window, nfft)) * 2.0 / np.sum(window)
        power += n * amp**2
    # Averaging power (not amplitude) is the Welch estimate; its root keeps the scale of a
    # single record's amplitude spectrum.
    amplitude = np.sqrt(power / lengths.sum())
    freq = np.fft.rfftfreq(nfft, 1.0 / rate)
    resolution = rate * lengths.sum() / np.sum(lengths**2)
    peak, fundamental = _peak_and_fundamental(freq, amplitude, resolution)
    return Spectrum(
        freq,
        amplitude,
        resolution=float(resolution),
        rate=rate,
        peak=peak,
        fundamental=fundamental,
        segments=len(parts),
    )


def _refine(freq: np.ndarray, amplitude: np.ndarray, k: int) -> float:
    """Frequency of the peak at bin ``k``, refined by a parabola through its neighbours."""
    peak = freq[k]
    if 1 <= k < amplitude.size - 1:
        a, b, c = amplitude[k - 1], amplitude[k], amplitude[k + 1]
        denom = a - 2.0 * b + c
        if denom < 0.0:
            peak = freq[k] + 0.5 * (a - c) / denom * (freq[1] - freq[0])
    return float(peak)


def _peak_and_fundamental(
    freq: np.ndarray, amplitude: np.ndarray, resolution: float
) -> tuple[float, float]:
    """Largest peak and fundamental [Hz] of an amplitude spectrum (module docstring)."""
    k_peak = int(np.argmax(amplitude[1:])) + 1
    peak = _refine(freq, amplitude, k_peak)
    if amplitude[k_peak] <= 0.0:
        return peak, peak  # a zero spectrum (a constant): nothing to choose from
    floor = float(np.median(amplitude[1:]))
    inner = amplitude[1:-1]
    local = np.flatnonzero((inner > amplitude[:-2]) & (inner >= amplitude[2:])) + 1
    strong = local[
        (amplitude[local] >= FUNDAMENTAL_RATIO * amplitude[k_peak])
        & (amplitude[local] >= NOISE_RATIO * floor)
    ]
    strong = np.union1d(strong, [k_peak])  # the largest peak counts even at the Nyquist bin
    f_strong = np.array([_refine(freq, amplitude, int(k)) for k in strong])
    p_strong = amplitude[strong] ** 2
    delta = HARMONIC_TOLERANCE * resolution

    def harmonic(f: np.ndarray, f0: float) -> np.ndarray:
        """Harmonic number of each frequency ``f`` over ``f0``, 0 where it is none."""
        h = np.rint(f / f0)
        # The window grows with h (f0's error is multiplied), but stays under f0 / 4 so
        # that neighbouring harmonics' windows never overlap.
        tol = np.minimum(delta * (1.0 + h), 0.25 * f0)
        return np.where((h >= 1) & (np.abs(f - h * f0) <= tol), h, 0)

    best_f, best_power = peak, -1.0
    for f0 in np.sort(f_strong):
        if f0 > peak or (f0 < peak and f0 < 2.0 * resolution):
            continue
        h_peak = harmonic(np.array([peak]), f0)[0]
        if not 1 <= h_peak <= HARMONICS:
            continue
        explained = float(np.sum(p_strong[harmonic(f_strong, f0) > 0]))
        # Ascending order and a strict ">": the lowest candidate wins a tie.
        if explained > best_power * (1.0 + 1e-9):
            best_f, best_power = float(f0), explained
    return peak, best_f


def _periodicity(x: np.ndarray, parts: list[slice], lag: float) -> float:
    """Pearson autocorrelation [-] at a lag of ``lag`` samples, pooled over the segments."""
    centred = [x[s] - np.mean(x[s]) for s in parts]
    base = int(round(lag))
    if base + 1 > max(c.size for c in centred) - 2:
        return 0.0  # no segment spans the period: no evidence of periodicity
    r = []
    for shift in (base - 1, base, base + 1):
        num = first = second = 0.0
        for c in centred:
            if c.size > shift:
                a, b = c[: c.size - shift], c[shift:]
                num += float(a @ b)
                first += float(a @ a)
                second += float(b @ b)
        r.append(num / np.sqrt(first * second) if first * second > 0.0 else 0.0)
    # The period is rarely a whole number of samples: a parabola through the three lags
    # around it reads the correlation at the fractional lag (a sine's stays near 1).
    u = lag - base
    value = r[1] + 0.5 * u * (r[2] - r[0]) + 0.5 * u**2 * (r[2] - 2.0 * r[1] + r[0])
    return float(np.clip(value, -1.0, 1.0))


def _mask_array(mask: np.ndarray) -> np.ndarray:
    """``mask`` as a 1-D boolean array (0/1 numbers accepted)."""
    m = np.asarray(mask)
    if m.ndim != 1:
        raise InvalidInput("mask", f"array of shape {m.shape}", "a 1-D boolean array")
    if m.dtype == bool:
        return m
    if m.size == 0:
        return np.zeros(0, dtype=bool)
    if np.issubdtype(m.dtype, np.number) and np.all((m == 0) | (m == 1)):
        return m.astype(bool)
    raise InvalidInput("mask", f"array of dtype {m.dtype}", "a 1-D boolean array (or of 0/1)")


def _prepare(
    force: np.ndarray,
    rate: float | None,
    t: np.ndarray | None,
    mask: np.ndarray | None,
    min_segment: int,
) -> tuple[np.ndarray, float, bool, list[slice]]:
    """The force on a uniform grid, its rate [Hz], whether it was resampled, and the
    segments to evaluate (the whole record without a mask)."""
    m = None if mask is None else _mask_array(mask)
    x, rate, resampled, m = _uniform(force, rate, t, m)
    if (
        isinstance(min_segment, bool)
        or not isinstance(min_segment, (int, np.integer))
        or min_segment < 1
    ):
        raise InvalidInput("min_segment", min_segment, "an integer >= 1 [samples]")
    if m is None:
        return x, rate, resampled, [slice(0, x.size)]
    parts = segments(m, min_segment)
    if not parts:
        raise InvalidInput(
            "mask",
            f"{int(m.sum())} True samples in no run of >= {min_segment}",
            f"a mask with a run of at least {min_segment} contiguous True samples",
        )
    total = sum(s.stop - s.start for s in parts)
    if total < MIN_SAMPLES:
        raise InvalidInput(
            "mask", f"{total} samples in its runs", f"at least {MIN_SAMPLES} masked samples"
        )
    return x, rate, resampled, parts


def _uniform(
    force: np.ndarray, rate: float | None, t: np.ndarray | None, mask: np.ndarray | None
) -> tuple[np.ndarray, float, bool, np.ndarray | None]:
    """The force on a uniform grid, its rate [Hz], whether it was resampled, and the mask
    on that grid."""
    x = finite_array("force", force)
    if x.ndim != 1:
        raise InvalidInput("force", f"array of shape {x.shape}", "a 1-D array of samples [N]")
    if x.size < MIN_SAMPLES:
        raise InvalidInput("force", f"{x.size} samples", f"at least {MIN_SAMPLES} samples")
    if mask is not None and mask.size != x.size:
        raise InvalidInput(
            "mask", f"{mask.size} entries", f"one entry per force sample ({x.size})"
        )
    if (rate is None) == (t is None):
        raise InvalidInput(
            "rate/t",
            (rate, "t" if t is not None else None),
            "exactly one of rate [Hz] or a time vector t [s]",
        )
    if rate is not None:
        return x, positive("rate", rate), False, mask
    tt = finite_array("t", t, (x.size,))
    dt = np.diff(tt)
    if np.any(dt <= 0.0):
        bad = int(np.flatnonzero(dt <= 0.0)[0])
        raise InvalidInput(
            "t",
            f"t[{bad + 1}]={tt[bad + 1]:.6g} s after t[{bad}]={tt[bad]:.6g} s",
            "strictly increasing sample times [s]",
        )
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) <= UNIFORM_TOLERANCE * step:
        return x, 1.0 / step, False, mask
    grid = tt[0] + step * np.arange(int(np.floor((tt[-1] - tt[0]) / step + 1e-9)) + 1)
    logger.info(
        "non-uniform time vector: resampled %d samples onto %d at %.6g Hz",
        x.size,
        grid.size,
        1.0 / step,
    )
    if mask is not None:
        # A grid sample counts only if both samples it is interpolated from count.
        mask = np.interp(grid, tt, mask.astype(float)) >= 1.0 - 1e-9
    return np.interp(grid, tt, x), 1.0 / step, True, mask


def shape_moments(x: np.ndarray) -> tuple[float, float]:
    """Sample skewness ``m3 / m2**1.5`` and excess kurtosis ``m4 / m2**2 - 3`` [-] of the
    1-D array ``x``, biased (``m_k`` the k-th central moment), NaN for a signal that is
    constant to rounding.

    The operations of ``scipy.stats.skew(x, bias=True)`` and ``scipy.stats.kurtosis(x,
    fisher=True, bias=True)``, in their order (the same bits), without importing
    ``scipy.stats``: that import was most of a second of every planning process's start.
    """
    mean = np.mean(x, axis=0, keepdims=True)
    d = x - mean
    d2 = d**2
    m2, m3, m4 = np.mean(d2, axis=0), np.mean(d2 * d, axis=0), np.mean(d2**2, axis=0)
    if m2 <= (np.finfo(m2.dtype).eps * mean[0]) ** 2:
        return math.nan, math.nan
    return float(m3 / m2**1.5), float(m4 / m2**2.0 - 3)


__all__ = [
    "FeatureRow",
    "FEATURE_NAMES",
    "FEATURE_UNITS",
    "FUNDAMENTAL_RATIO",
    "HARMONICS",
    "MIN_CYCLES",
    "MIN_SAMPLES",
    "NOISE_RATIO",
    "PERIODICITY_MIN",
    "FeatureWarning",
    "Features",
    "Spectrum",
    "features",
    "shape_moments",
    "segments",
    "spectrum",
]
