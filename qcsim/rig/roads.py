"""Road profiles w(t) in metres (the excitation of eq. 5; on the rig w = f_e / K, eq. 4).

Every road is a frozen dataclass, callable on a time array in seconds, deterministic for its seed:
the random draws happen once, in `__post_init__`, so the same road object (or the same
parameters and seed) always gives the same profile, bit for bit.

Spectra generated:
  * `RandomRoad`: a random-phase multisine with a flat one-sided PSD S_w(f) = rms²/B for
    0 < f ≤ B (B the bandwidth) and nothing above; components every Δf = 1/period_s, each of
    amplitude rms·sqrt(2/N), phases uniform on [0, 2π). Its RMS is exactly `rms_m` over a period.
  * `Iso8608Road`: ISO 8608 displacement PSD G_d(n) = G_d(n0)·(n/n0)^-2, n0 = 0.1 cycle/m, with the
    class's geometric-mean G_d(n0) (A: 16e-6 m³, each class ×4 up to H), between n_min and n_max
    (default 0.011–2.83 cycles/m), driven at speed v: temporal frequency f = v·n.
  * `ChirpRoad`: an exponential sine sweep (equal time per octave) from f0 to f1 over sweep_s
    seconds, then f1 held (its law: the class's docstring).
Sine, random, ISO and chirp roads fade in over `fade_in_s` with a raised cosine, so the rig is not kicked
by a step at t = 0; the metrics window starts after it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib

import numpy as np
import scipy.fft

from qcsim.errors import QcsimInputError, require_finite as _finite, require_seed
from qcsim.rig.csv_input import read_csv

ISO8608_CLASSES = "ABCDEFGH"
# The rig's travel is centimetres: a road displacement beyond this is a unit mistake, not a road.
MAX_ROAD_M = 0.5


def _mm(metres: float) -> str:
    return f"{1e3 * metres:.3g} mm"


def _fade(t, fade_in_s):
    """The raised-cosine fade-in factor at t: 0 at t <= 0, 1 from fade_in_s on."""
    if fade_in_s <= 0 or (t.size and t.min() >= fade_in_s):
        return np.ones_like(t)  # past the fade: the formula below gives 1.0 exactly there too
    x = np.clip(t / fade_in_s, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


class _Road:
    """What every road kind carries: its own rules, read by every part of qcsim that handles roads
    (the command line, calibration, the settings' checks and default window, the Gym environment,
    the batch engine), so a road kind is one class here.

      `describe()`           the road's kind and settings, for metrics.json;
      `label()`              the road in words with the settings that shape it (figure titles);
      `max_frequency_hz`     the highest frequency the road holds (None: not band-limited by
                             construction), set by `frequency_setting` (the Nyquist checks);
      `amplitude_setting`    the setting `--amplitude` and the amplitude calibration set (None: none);
      `flags`                the command line's road flags (without --) and the settings they set,
                             beside --amplitude and --seed (`command_line_flags()`);
      `takes_seed()`         whether the road has a `seed` setting (random draws; --seed, the Gym
                             environment's reset(seed=...));
      `event`                a road of one event rather than a stationary excitation: its metrics
                             describe the event too, and the default metrics window starts at 0;
      `shareable`            rigs may share one evaluation of the road when its settings are equal
                             (False: a road read from a file is only itself);
      `gap_warning`          warn after a run whose suspension RMS is far beyond the bump-spring gap;
      `check_window(w)`      refuse a metrics window (t0, t1) that misses the road's event.
    """

    max_frequency_hz = None
    frequency_setting = ""
    smooth = False  # infinitely differentiable, but for the kinks listed by kinks_s()
    amplitude_setting: str | None = None
    flags: dict = {}
    event = False
    shareable = True
    gap_warning = False

    @classmethod
    def takes_seed(cls) -> bool:
        return any(f.name == "seed" for f in dataclasses.fields(cls))

    @classmethod
    def command_line_flags(cls) -> dict:
        """{flag without --: setting} of this road kind: --amplitude, --seed and its own `flags`."""
        out = {"amplitude": cls.amplitude_setting} if cls.amplitude_setting else {}
        return {**out, **({"seed": "seed"} if cls.takes_seed() else {}), **cls.flags}

    def label(self) -> str:
        return f"{self.kind} road"

    def check_window(self, window_s) -> None:
        """Refuse a metrics window that this road's metrics cannot describe (default: any is fine)."""

    def kinks_s(self) -> tuple:
        return ()

    def smooth_on(self, t0: float, t1: float) -> bool:
        """Whether w is smooth on [t0, t1] (a polynomial may stand in for it there)."""
        return self.smooth and not any(t0 < k < t1 for k in self.kinks_s())

    def describe(self) -> dict:
        return {"kind": self.kind, **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)}}

    def settings(self) -> dict:
        """The `[road]` table that builds this road again (settings.toml)."""
        return {"kind": self.kind, **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)}}


class _Faded(_Road):
    """A smooth profile faded in over fade_in_s: its second derivative jumps where the fade ends."""

    smooth = True

    def kinks_s(self) -> tuple:
        return (self.fade_in_s,) if self.fade_in_s > 0 else ()


class _Multisine(_Faded):
    """Σ a_k cos(2π f_k t + φ_k), evaluated in blocks to bound memory."""

    def _multisine(self, t):
        t = np.asarray(t, dtype=float)
        flat = t.reshape(-1)
        out = np.empty_like(flat)
        block = max(1, 2_000_000 // max(len(self._freqs), 1))
        for start in range(0, len(flat), block):
            chunk = flat[start:start + block, None]
            out[start:start + block] = np.cos(2 * np.pi * self._freqs * chunk + self._phases) @ self._amps
        return out.reshape(t.shape)


@dataclasses.dataclass(frozen=True)
class SineRoad(_Faded):
    """w(t) = amplitude·sin(2π f t), faded in (paper: the 4 Hz sinusoidal road)."""

    amplitude_m: float = 1e-3
    frequency_hz: float = 4.0
    fade_in_s: float = 0.5
    kind = "sine"
    end_s = math.inf

    frequency_setting = "frequency_hz"
    amplitude_setting = "amplitude_m"
    flags = {"frequency": "frequency_hz"}

    def label(self) -> str:
        return f"sine road, amplitude {_mm(self.amplitude_m)} at {self.frequency_hz:g} Hz"

    def __post_init__(self):
        _finite("road.amplitude_m", self.amplitude_m, f"a finite number >= 0 and <= {MAX_ROAD_M} (metres)",
                lambda v: 0 <= v <= MAX_ROAD_M)
        _finite("road.frequency_hz", self.frequency_hz, "a finite number > 0 (hertz)", lambda v: v > 0)
        _finite("road.fade_in_s", self.fade_in_s, "a finite number >= 0 (seconds)", lambda v: v >= 0)

    @property
    def max_frequency_hz(self) -> float:
        return self.frequency_hz

    def __call__(self, t_s):
        t = np.asarray(t_s, dtype=float)
        return self.amplitude_m * np.sin(2 * np.pi * self.frequency_hz * t) * _fade(t, self.fade_in_s)


# harmonic_sum evaluates a long period's grid in chunks of this many points, each padded to it, so
# a point's value never depends on how many points follow it (a 15 s run's road is a 25 s run's,
# bit for bit); a default road block (1000 periods of 20 steps) is one chunk.
CHUNK_POINTS = 20_000
# RandomRoad's FFT path: how far (ulps of the grid's largest time) a time may sit from t0 + jP/m. The
# rig's grids, (j + ½)h and jΔt, are within 2 at the usual steps (each side of the comparison rounds
# once or twice), 3.3 at worst over steps of 1e-6 to 1e-2 s and periods to 1e4 s; a grid beyond it
# takes the first-order correction below, not the direct sum.
GRID_ULPS = 4
# Beyond that, and up to 2πf_max·|t − g| = NEAR_GRID, a first-order correction (RandomRoad._on_fft_grid)
NEAR_GRID = 1e-8
# Its chunk plans are kept for up to this many points (components + chunk): at the default 21 000,
# about 1 MB a plan; eight plans at the limit, 34 MB.
PLAN_CACHE_POINTS = 1 << 17


def harmonic_sum(coeffs, m: int, count: int) -> np.ndarray:
    """x_j = Re Σ_{k=0}^{K} c_k e^{2πi kj/m} for j = 0 … count − 1 (any K, aliasing included).

    A period short beside the chunks (m <= 4·(CHUNK_POINTS + K), K < m/2, as the control ticks' grid
    of a road) is one inverse FFT of the whole period, tiled. A long one (a road block at the physics
    step: 20 000 points of a 400 000-point period) goes by Bluestein's chirp z-transform, chunk by
    chunk: kj = (k² + j² − (j − k)²)/2 turns the sum into a convolution of c_k e^{iπk²/m} with
    e^{−iπd²/m}, two FFTs of CHUNK_POINTS + K points a chunk, the chunk at j0 from the coefficients
    c_k e^{2πi k·j0/m} (1.0 against 11 ms for that block, the same sum to 5e-15 of its RMS).
    scipy.signal.CZT does this too, but raises w to k²/2 in floating point: on that block it was off
    by 7e-10 of the RMS. Here every phase (πn²/m, 2πk·j0/m) is reduced exactly, in integers, before
    the exponential (3e-15).
    """
    coeffs = np.asarray(coeffs, dtype=complex)
    n_coeffs = len(coeffs)
    if n_coeffs <= m // 2 and m <= 4 * (CHUNK_POINTS + n_coeffs):
        spectrum = np.zeros(m // 2 + 1, dtype=complex)
        spectrum[:n_coeffs] = coeffs
        spectrum[0] = 2 * coeffs[0].real  # irfft halves the mean and drops its imaginary part
        period = np.fft.irfft(spectrum, n=m) * (m / 2)  # irfft divides by m; Re(c e^{iθ}) is c/2 per side
    else:
        period = _chirp_z(coeffs, m, min(count, m))
    return period[:count] if count <= m else np.tile(period, -(-count // m))[:count]  # x_j = x_{j mod m}


def _chirp_z(coeffs, m: int, points: int) -> np.ndarray:
    """harmonic_sum's first `points` (<= m) values by the chirp z-transform, CHUNK_POINTS at a time."""
    n_coeffs = len(coeffs)
    plan = _chirp_plan if n_coeffs + CHUNK_POINTS <= PLAN_CACHE_POINTS else _chirp_plan.__wrapped__
    chirp_in, chirp_out, kernel_fft = plan(m, n_coeffs, CHUNK_POINTS)
    k = np.arange(n_coeffs, dtype=np.int64)
    out = np.empty(points)
    for j0 in range(0, points, CHUNK_POINTS):
        shifted = coeffs * np.exp(2j * np.pi * ((k * j0) % m) / m) if j0 else coeffs
        convolved = scipy.fft.ifft(scipy.fft.fft(shifted * chirp_in, len(kernel_fft)) * kernel_fft)
        out[j0:j0 + CHUNK_POINTS] = (convolved[:CHUNK_POINTS] * chirp_out).real[:points - j0]
    return out


@functools.lru_cache(maxsize=8)
def _chirp_plan(m: int, n_coeffs: int, count: int):
    """The chirps and the kernel's FFT of harmonic_sum's chunks: the same for every road block of
    one period and step, so a batch of rigs with different seeds computes them once (kept for up to
    PLAN_CACHE_POINTS points: a road of 10⁷ components would hold half a gigabyte a plan)."""
    n = np.arange(max(n_coeffs, count), dtype=np.int64)
    chirp = np.exp(1j * np.pi * ((n * n) % (2 * m)) / m)  # e^{iπn²/m}, n² reduced mod 2m exactly
    size = scipy.fft.next_fast_len(n_coeffs + count - 1)
    kernel = np.zeros(size, dtype=complex)  # e^{−iπd²/m} for d = j − k, from −K to count − 1, wrapped
    kernel[:count] = chirp[:count].conj()
    kernel[size - n_coeffs + 1:] = chirp[n_coeffs - 1:0:-1].conj()
    plan = chirp[:n_coeffs], chirp[:count], scipy.fft.fft(kernel)
    for array in plan:
        array.flags.writeable = False  # shared by every caller and thread
    return plan


@dataclasses.dataclass(frozen=True)
class RandomRoad(_Multisine):
    """Band-limited random road: flat PSD up to `bandwidth_hz`, RMS `rms_m` (paper: 5 Hz)."""

    rms_m: float = 1e-3
    bandwidth_hz: float = 5.0
    seed: int = 0
    period_s: float = 200.0
    fade_in_s: float = 0.5
    kind = "random"
    end_s = math.inf

    frequency_setting = "bandwidth_hz"
    amplitude_setting = "rms_m"
    flags = {"bandwidth": "bandwidth_hz"}

    def label(self) -> str:
        return f"random road, RMS {_mm(self.rms_m)} up to {self.bandwidth_hz:g} Hz, seed {self.seed}"

    def __post_init__(self):
        _finite("road.rms_m", self.rms_m, f"a finite RMS >= 0 and <= {MAX_ROAD_M} (metres)",
                lambda v: 0 <= v <= MAX_ROAD_M)
        _finite("road.bandwidth_hz", self.bandwidth_hz, "a finite number > 0 (hertz)", lambda v: v > 0)
        _finite("road.period_s", self.period_s, "a finite number > 0 and <= 1e4 (seconds)", lambda v: 0 < v <= 1e4)
        _finite("road.fade_in_s", self.fade_in_s, "a finite number >= 0 (seconds)", lambda v: v >= 0)
        require_seed("road.seed", self.seed)
        if self.bandwidth_hz * self.period_s > 1e7:
            raise QcsimInputError("road.bandwidth_hz", self.bandwidth_hz,
                                  f"at most 1e7 components: bandwidth × period <= 1e7 (period {self.period_s} s)")
        n = max(1, int(math.floor(self.bandwidth_hz * self.period_s)))
        rng = np.random.default_rng(self.seed)
        object.__setattr__(self, "_freqs", np.arange(1, n + 1) / self.period_s)
        object.__setattr__(self, "_phases", rng.uniform(0.0, 2 * np.pi, n))
        object.__setattr__(self, "_amps", np.full(n, self.rms_m * math.sqrt(2.0 / n)))

    @property
    def max_frequency_hz(self) -> float:
        return self.bandwidth_hz

    def __call__(self, t_s):
        t = np.asarray(t_s, dtype=float)
        fast = self._on_fft_grid(t)
        return (fast if fast is not None else self._multisine(t)) * _fade(t, self.fade_in_s)

    def _on_fft_grid(self, t):
        """The same sum by harmonic_sum when t is, or is near, the grid g_j = t0 + jP/m for a whole m.

        The components are the harmonics k/P of the period P, so on g_j = t0 + jΔt with P = MΔt
        w_j = Re Σ_k c_k e^{2πi kj/M}, c_k = a_k e^{i(2π k t0/P + φ_k)}: exact to rounding
        (~1e-15 of the RMS), and O((n + N) log(n + N)) for n points and N components instead of O(n·N).
        Where t is that grid only to within 2πf_max·|t − g| <= NEAR_GRID (a step written as a rounded
        decimal, a wobble), the value is w(g) + w'(g)(t − g), w' by a second such sum: the dropped
        second-order term is below 5e-17 of each component's amplitude. Farther: None (the direct sum).
        """
        if t.ndim != 1 or len(t) < 64:
            return None
        step = float((t[-1] - t[0]) / (len(t) - 1))  # a Python float: no overflow warnings below
        if not 0 < step < math.inf:
            return None
        per_period = self.period_s / step
        if not 0.5 < per_period < 2 ** 53:  # 2⁵³: a step of 1e-14 s at the default period, beyond exact integer phases
            return None
        m = round(per_period)
        grid = t[0] + np.arange(len(t)) * (self.period_s / m)
        offset = t - grid
        worst = float(np.max(np.abs(offset)))
        # t is the grid to its own rounding (a few ulps of its largest time: the rig's grids), or
        # near enough for the first-order correction, or not (NaN anywhere fails both)
        exact = worst <= GRID_ULPS * np.finfo(float).eps * max(abs(t[0]), abs(t[-1]))
        if not (exact or worst * 2 * np.pi * self._freqs[-1] <= NEAR_GRID):
            return None
        k = np.arange(1, len(self._freqs) + 1)
        coeffs = np.zeros(len(k) + 1, dtype=complex)  # c_0 = 0: the road has no mean
        coeffs[k] = self._amps * np.exp(1j * (2 * np.pi * k * t[0] / self.period_s + self._phases))
        on_grid = harmonic_sum(coeffs, m, len(t))
        if exact:
            return on_grid
        slope = harmonic_sum(coeffs * (2j * np.pi * np.arange(len(k) + 1) / self.period_s), m, len(t))
        return on_grid + slope * offset

    def describe(self) -> dict:
        return {**super().describe(),
                "spectrum": "flat one-sided PSD rms^2/bandwidth on (0, bandwidth], random-phase multisine"}


@dataclasses.dataclass(frozen=True)
class Iso8608Road(_Multisine):
    """ISO 8608 road of class A–H driven at `speed_m_per_s` (see the module docstring)."""

    road_class: str = "A"
    speed_m_per_s: float = 10.0
    seed: int = 0
    n_min_per_m: float = 0.011
    n_max_per_m: float = 2.83
    n_components: int = 2000
    fade_in_s: float = 0.5
    kind = "iso8608"
    end_s = math.inf

    frequency_setting = "speed_m_per_s"
    flags = {"iso-class": "road_class", "speed": "speed_m_per_s"}
    gap_warning = True  # a rough class at speed drives the rig on its bump springs

    def label(self) -> str:
        return f"ISO 8608 class {self.road_class.upper()} road at {self.speed_m_per_s:g} m/s, seed {self.seed}"

    def __post_init__(self):
        if (not isinstance(self.road_class, str) or self.road_class.upper() not in ISO8608_CLASSES
                or len(self.road_class) != 1):
            raise QcsimInputError("road.road_class", self.road_class, "one of A, B, C, D, E, F, G, H")
        _finite("road.speed_m_per_s", self.speed_m_per_s, "a finite number > 0 and <= 100 (m/s)",
                lambda v: 0 < v <= 100)
        _finite("road.n_min_per_m", self.n_min_per_m, "a finite number > 0 (cycles/m)", lambda v: v > 0)
        _finite("road.n_max_per_m", self.n_max_per_m, f"a finite number > n_min={self.n_min_per_m} (cycles/m)",
                lambda v: v > self.n_min_per_m)
        _finite("road.fade_in_s", self.fade_in_s, "a finite number >= 0 (seconds)", lambda v: v >= 0)
        if (isinstance(self.n_components, bool) or not isinstance(self.n_components, int)
                or not 1 <= self.n_components <= 100_000):
            raise QcsimInputError("road.n_components", self.n_components, "a whole number from 1 to 100000")
        require_seed("road.seed", self.seed)
        gd0 = self.gd_n0_m3
        dn = (self.n_max_per_m - self.n_min_per_m) / self.n_components
        n = self.n_min_per_m + dn * (np.arange(self.n_components) + 0.5)
        rng = np.random.default_rng(self.seed)
        object.__setattr__(self, "_freqs", self.speed_m_per_s * n)
        object.__setattr__(self, "_phases", rng.uniform(0.0, 2 * np.pi, self.n_components))
        object.__setattr__(self, "_amps", np.sqrt(2.0 * gd0 * (n / 0.1) ** -2 * dn))

    @property
    def max_frequency_hz(self) -> float:
        return self.speed_m_per_s * self.n_max_per_m

    @property
    def gd_n0_m3(self) -> float:
        """Geometric-mean displacement PSD of the class at n0 = 0.1 cycle/m, m³."""
        return 16e-6 * 4.0 ** ISO8608_CLASSES.index(self.road_class.upper())

    def __call__(self, t_s):
        t = np.asarray(t_s, dtype=float)
        return self._multisine(t) * _fade(t, self.fade_in_s)

    def describe(self) -> dict:
        return {**super().describe(), "road_class": self.road_class.upper(), "gd_n0_m3": self.gd_n0_m3}


@dataclasses.dataclass(frozen=True)
class ChirpRoad(_Faded):
    """A slow sine sweep: w(t) = A·sin φ(t), faded in, with the instantaneous frequency
    f(t) = φ'(t)/2π = f0·r^(t/T), r = f1/f0, for 0 <= t <= T (an exponential sweep: each octave takes
    the same time, T·ln 2/ln r), and f1 held after T. So
        φ(t) = 2π f0 T (r^(t/T) − 1) / ln r            for t <= T,
        φ(t) = φ(T) + 2π f1 (t − T)                    for t > T,
    (A = amplitude_m, f0 = f_start_hz, f1 = f_end_hz, T = sweep_s): scipy.signal.chirp's
    "logarithmic" method, as a sine. w'' jumps where the fade ends and at T (φ'' does)."""

    amplitude_m: float = 1e-3
    f_start_hz: float = 0.5
    f_end_hz: float = 15.0
    sweep_s: float = 40.0
    fade_in_s: float = 0.5
    kind = "chirp"
    end_s = math.inf

    frequency_setting = "f_end_hz"
    amplitude_setting = "amplitude_m"

    def label(self) -> str:
        return (f"chirp road, amplitude {_mm(self.amplitude_m)}, {self.f_start_hz:g} to {self.f_end_hz:g} Hz "
                f"in {self.sweep_s:g} s")

    def __post_init__(self):
        _finite("road.amplitude_m", self.amplitude_m, f"a finite number >= 0 and <= {MAX_ROAD_M} (metres)",
                lambda v: 0 <= v <= MAX_ROAD_M)
        _finite("road.f_start_hz", self.f_start_hz, "a finite number > 0 (hertz)", lambda v: v > 0)
        _finite("road.f_end_hz", self.f_end_hz, f"a finite number > f_start_hz = {self.f_start_hz:g} (hertz)",
                lambda v: v > self.f_start_hz)
        _finite("road.sweep_s", self.sweep_s, "a finite number > 0 (seconds)", lambda v: v > 0)
        _finite("road.fade_in_s", self.fade_in_s, "a finite number >= 0 (seconds)", lambda v: v >= 0)

    @property
    def max_frequency_hz(self) -> float:
        return self.f_end_hz

    def kinks_s(self) -> tuple:
        return (*super().kinks_s(), self.sweep_s)

    def frequency_at(self, t_s):
        """The instantaneous frequency f(t), Hz."""
        t = np.asarray(t_s, dtype=float)
        return self.f_start_hz * (self.f_end_hz / self.f_start_hz) ** (np.minimum(t, self.sweep_s) / self.sweep_s)

    def phase_at(self, t_s):
        """φ(t), radians (the class's docstring)."""
        t = np.asarray(t_s, dtype=float)
        f0, f1, big_t = self.f_start_hz, self.f_end_hz, self.sweep_s
        log_r = math.log(f1 / f0)
        swept = 2 * np.pi * f0 * big_t * np.expm1(np.minimum(t, big_t) * log_r / big_t) / log_r
        return swept + 2 * np.pi * f1 * np.maximum(t - big_t, 0.0)

    def __call__(self, t_s):
        t = np.asarray(t_s, dtype=float)
        return self.amplitude_m * np.sin(self.phase_at(t)) * _fade(t, self.fade_in_s)


@dataclasses.dataclass(frozen=True)
class BumpRoad(_Road):
    """A single raised-cosine bump: w = h/2·(1 − cos(2π(t − t0)/T)) for t0 ≤ t ≤ t0 + T."""

    height_m: float = 5e-3
    duration_s: float = 0.1
    start_s: float = 1.0
    kind = "bump"
    end_s = math.inf

    frequency_setting = "duration_s"
    amplitude_setting = "height_m"
    event = True

    def label(self) -> str:
        return f"bump road, {_mm(self.height_m)} high, {self.duration_s:g} s long at {self.start_s:g} s"

    def check_window(self, window_s) -> None:
        """A bump's event metrics describe the bump: it must start before the run ends, and end after
        the metrics window starts (else every event metric is 0, or misses the bump)."""
        t0, t1 = window_s
        if self.start_s >= t1:
            raise QcsimInputError("road.start_s", self.start_s, f"a bump that starts before the run ends ({t1:g} s); "
                                                                "after it, every event metric would be 0")
        end = self.start_s + self.duration_s
        if end <= t0:
            raise QcsimInputError("run.transient_s", t0, f"a metrics window that starts before the bump ends "
                                                         f"({end:g} s); after it, the event metrics would miss "
                                                         "the bump")

    def __post_init__(self):
        _finite("road.height_m", self.height_m, f"a finite bump height within ±{MAX_ROAD_M} (metres)",
                lambda v: abs(v) <= MAX_ROAD_M)
        _finite("road.duration_s", self.duration_s, "a finite number > 0 (seconds)", lambda v: v > 0)
        _finite("road.start_s", self.start_s, "a finite number >= 0 (seconds)", lambda v: v >= 0)

    @property
    def max_frequency_hz(self) -> float:
        """The raised cosine's main lobe ends at 2/T; the sidelobes beyond fall off as f⁻³."""
        return 2.0 / self.duration_s

    def __call__(self, t_s):
        t = np.asarray(t_s, dtype=float)
        phase = np.clip((t - self.start_s) / self.duration_s, 0.0, 1.0)
        return 0.5 * self.height_m * (1.0 - np.cos(2 * np.pi * phase))


@dataclasses.dataclass(frozen=True)
class CsvRoad(_Road):
    """A measured profile from a CSV file of (t in s, w in m), linearly interpolated.

    Read by qcsim.rig.csv_input (plain decimal numbers only; a byte-order mark dropped); an optional
    header row of distinct names is skipped; times strictly increasing from 0, |w| <= MAX_ROAD_M.
    """

    path: str
    kind = "csv"
    flags = {"road-file": "path"}
    event = True
    shareable = False  # a file's profile is only itself (its settings do not say its numbers)

    def label(self) -> str:
        return f"CSV road {pathlib.Path(self.path).name}"

    def __post_init__(self):
        if not isinstance(self.path, (str, pathlib.Path)) or not str(self.path):
            raise QcsimInputError("road.path", self.path, "the path of a CSV file, as text")
        t, w = _read_road_csv(pathlib.Path(self.path))
        object.__setattr__(self, "path", str(pathlib.Path(self.path).resolve()))  # provenance: where it was read
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_w", w)

    @property
    def end_s(self) -> float:
        return float(self._t[-1])

    def __call__(self, t_s):
        return np.interp(np.asarray(t_s, dtype=float), self._t, self._w)

    def describe(self) -> dict:
        return {**super().describe(), "samples": int(len(self._t)), "end_s": self.end_s}


def _read_road_csv(path: pathlib.Path):
    """(t, w) of a road file: two columns of plain numbers (qcsim.rig.csv_input), an optional header,
    w within ±MAX_ROAD_M, times strictly increasing from 0."""
    name = "road_file"
    table = read_csv(path, name, "t_s, w_m rows", header="optional", columns=2)
    if len(table.rows) < 2:
        raise QcsimInputError(name, str(path), "at least two rows of t_s, w_m")
    data = table.numbers()
    beyond = np.flatnonzero(np.abs(data[:, 1]) > MAX_ROAD_M)
    if len(beyond):
        raise table.refuse(beyond[0], 1, f"road displacements w_m within ±{MAX_ROAD_M} m (the column is metres)")
    if np.any(np.diff(data[:, 0]) <= 0):
        first = int(np.flatnonzero(np.diff(data[:, 0]) <= 0)[0]) + 1
        raise QcsimInputError(name, table.where(first), "strictly increasing times in the first column")
    if data[0, 0] != 0:
        raise QcsimInputError(name, table.where(0), f"times starting at 0 s (first is {data[0, 0]} s)")
    return data[:, 0].copy(), data[:, 1].copy()


@dataclasses.dataclass(frozen=True, eq=False)
class UserRoad(_Road):
    """A user's road named by a SPEC (`kind`), built with `options` by qcsim.sim.user_code, which
    also checks every displacement it gives (finite, within ±MAX_ROAD_M); `bandwidth_hz` its
    highest frequency (the Nyquist checks)."""

    kind: str
    options: dict = dataclasses.field(default_factory=dict)
    end_s = math.inf
    frequency_setting = "bandwidth_hz"
    shareable = False  # its settings do not say its numbers: only itself

    @classmethod
    def wrapping(cls, kind: str, options: dict, w, bandwidth_hz: float) -> UserRoad:
        road = cls(kind, dict(options))
        object.__setattr__(road, "_w", w)
        object.__setattr__(road, "_bandwidth_hz", bandwidth_hz)
        return road

    @property
    def bandwidth_hz(self) -> float:
        return self._bandwidth_hz

    @property
    def max_frequency_hz(self) -> float:
        return self._bandwidth_hz

    def __call__(self, t_s):
        return self._w(t_s)

    def label(self) -> str:
        return f"{self.kind.rpartition(':')[2] or self.kind} road"

    def describe(self) -> dict:
        return {"kind": self.kind, "options": dict(self.options), "bandwidth_hz": self._bandwidth_hz}

    def settings(self) -> dict:
        return {"kind": self.kind, **({"options": dict(self.options)} if self.options else {})}


def shareable(road) -> bool:
    """Whether rigs may share one evaluation of `road` with any equal road (its class's `shareable`)."""
    return isinstance(road, _Road) and road.shareable


ROADS = {"sine": SineRoad, "random": RandomRoad, "iso8608": Iso8608Road, "bump": BumpRoad, "csv": CsvRoad,
         "chirp": ChirpRoad}


def make_road(kind: str, **settings):
    """Build a road by name; settings are the dataclass fields of that road."""
    if kind not in ROADS:
        raise QcsimInputError("road", kind, "one of " + ", ".join(ROADS))
    cls = ROADS[kind]
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(settings) - fields
    if unknown:
        raise QcsimInputError(f"road.{sorted(unknown)[0]}", settings[sorted(unknown)[0]],
                              f"{kind} road settings are " + ", ".join(sorted(fields)))
    return cls(**settings)
