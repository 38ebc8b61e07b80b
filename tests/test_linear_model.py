"""qcsim.linear_model and qcsim.closed_loop_model (qcsim.sim.linear): the continuous rig against
the closed forms of the 2- and 3-DOF quarter car, the models against the MuJoCo engine, the
closed loop against the stability report and against a direct simulation of a plug-in's loop, the
margins against the loop's own eigenvalues, and the doors' one-line errors."""

import control
import numpy as np
import pytest
import scipy.linalg

import qcsim
from qcsim.errors import QcsimInputError
from qcsim.sim.batch import run_batch
from qcsim.studies import frequency

REQUIRED = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "susp_m", "tire_m")


def _masses_springs(p, dof):
    """(M, Cd, K, f_w) of M q̈ + Cd q̇ + K q = f_w w, written from the rig's free-body diagrams
    (eq. 2-4, or eq. 2 and 5 with k2 = k2'K/(k2' + K)), not from qcsim's matrices."""
    m1, m2, c, k1 = p.m1_kg, p.m2_kg, p.c_Ns_per_m, p.k1_N_per_m
    if dof == 2:
        k2 = p.k2_tire_N_per_m * p.K_support_N_per_m / (p.k2_tire_N_per_m + p.K_support_N_per_m)
        return (np.diag([m1, m2]), np.array([[c, -c], [-c, c]]),
                np.array([[k1, -k1], [-k1, k1 + k2]]), np.array([0.0, k2]))
    kt, K, c3 = p.k2_tire_N_per_m, p.K_support_N_per_m, p.c3_table_Ns_per_m
    return (np.diag([m1, m2, p.m3_kg]), np.array([[c, -c, 0], [-c, c, 0], [0, 0, c3]]),
            np.array([[k1, -k1, 0], [-k1, k1 + kt, -kt], [0, -kt, kt + K]]), np.array([0.0, 0.0, K]))


@pytest.mark.parametrize("dof", [2, 3])
def test_undamped_natural_frequencies_are_the_mass_spring_eigenvalues(params, dof):
    """Without damping the poles are ±jω_i with ω_i² the generalised eigenvalues of (K, M); for
    dof=2 also the closed form ω² = [(k1(m1 + m2) + k2 m1) ∓ √(…² − 4 m1 m2 k1 k2)] / (2 m1 m2)."""
    p = params.replace(c_Ns_per_m=0.0, c3_table_Ns_per_m=0.0)
    poles = control.poles(qcsim.linear_model({"rig": {"c_Ns_per_m": 0.0, "c3_table_Ns_per_m": 0.0}}, dof=dof))
    M, _, K, _ = _masses_springs(p, dof)
    omega = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))
    assert np.max(np.abs(poles.real)) < 1e-9 * omega.max()
    assert np.sort(np.abs(poles.imag))[::2] == pytest.approx(omega, rel=1e-10)
    if dof == 2:
        m1, m2, k1, k2 = p.m1_kg, p.m2_kg, p.k1_N_per_m, p.k2_N_per_m
        s, q = k1 * (m1 + m2) + k2 * m1, np.sqrt((k1 * (m1 + m2) + k2 * m1) ** 2 - 4 * m1 * m2 * k1 * k2)
        assert omega == pytest.approx(np.sqrt([(s - q) / (2 * m1 * m2), (s + q) / (2 * m1 * m2)]), rel=1e-12)


@pytest.mark.parametrize("dof", [2, 3])
def test_frequency_response_is_the_damped_mass_spring_solve(params, dof):
    """G(jω) from the road and from u against (−ω²M + jωCd + K) q = f_w w + [1, −1, 0…] u, solved
    directly, for z1, z1 − z2, the tyre deflection and z̈1 = −ω² z1 (1e-9)."""
    sys = qcsim.linear_model(dof=dof)
    M, Cd, K, f_w = _masses_springs(params, dof)
    f_u = np.zeros(dof)
    f_u[:2] = [1.0, -1.0]
    for f in (0.3, 2.5, 11.0, 40.0):
        w = 2 * np.pi * f
        H = np.linalg.solve(-w ** 2 * M + 1j * w * Cd + K, np.column_stack([f_w, f_u]))
        tire = (H[1] - np.array([1.0, 0.0]) if dof == 2
                else params.tire_deflection_ratio * (H[1] - H[2]))
        expected = {"z1_m": H[0], "susp_m": H[0] - H[1], "tire_m": tire, "acc_z1_m_per_s2": -w ** 2 * H[0],
                    "vel_z1_m_per_s": 1j * w * H[0]}
        for name, value in expected.items():
            got = sys[[name], ["w_m", "u_N"]](1j * w)[0]
            assert got == pytest.approx(value, rel=1e-9, abs=1e-12 * np.max(np.abs(value))), (dof, f, name)


@pytest.mark.parametrize("dof", [2, 3])
def test_static_gains(params, dof):
    """A slow road lifts everything alike (z1/w = 1, no travel, no tyre deflection); the actuator,
    a force between body and wheel, compresses the suspension by u/k1 and loads the tyre not at all."""
    sys = qcsim.linear_model(dof=dof)
    dc = control.dcgain(sys[["z1_m", "susp_m", "tire_m", "u_applied_N"], ["w_m", "u_N"]])
    k1 = params.k1_N_per_m
    assert dc[:, 0] == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-12)
    assert dc[:, 1] == pytest.approx([1 / k1, 1 / k1, 0.0, 1.0], rel=1e-12, abs=1e-18)
    passive = qcsim.closed_loop_model({"run": {"method": "C"}}, dof=dof)  # the sampled plant: the same at DC
    dc = control.dcgain(passive[["z1_m", "susp_m", "tire_m"], ["w_m"]])
    assert dc == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)


def test_names_and_types():
    for dof, states in ((3, 6), (2, 4)):
        sys = qcsim.linear_model(dof=dof)
        assert sys.isctime() and sys.input_labels == ["w_m", "u_N"] and sys.nstates == states
        assert set(REQUIRED) <= set(sys.output_labels) and sys.state_labels[:2] == ["vel_z1_m_per_s", "z1_m"]
        assert sys.output_labels[:6] == ["acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m",
                                         "u_applied_N"]  # the plug-in interface's y, in order
    loop = qcsim.closed_loop_model({"run": {"method": "B"}})
    assert loop.isdtime() and loop.dt == 0.01 and loop.input_labels == ["w_m"]
    assert set(REQUIRED) <= set(loop.output_labels)
    assert loop.state_labels[-5:] == ["w_star_m", "u_pending_1_N", "u_pending_2_N", "u_pending_3_N", "u_pending_4_N"]
    assert qcsim.closed_loop_model({"run": {"method": "C"}}).nstates == 6


def _hybrid(sys, road, params, ticks, controller=None, linear_road=False):
    """A direct simulation of the sampled loop on the continuous model `sys` (linear_model): every
    physics step h its exact ZOH step with the road at the step's midpoint (the engine's vibrator
    force), or with `linear_road` the road linear between the sampling instants (the state
    augmented by w, whose slope is held over each period: exact); every Δt a measurement y (the
    force applied from then on, after the l-period delay line), the command u = controller(y).
    Rows of sys's outputs at the instants."""
    h, steps, lag, dt = params.timestep_s, params.steps_per_control, params.delay_periods, params.control_period_s
    n = sys.nstates
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    if linear_road:  # d/dt [x, w] = [[A, b_w], [0, 0]] [x, w] + [[b_u, 0], [0, 1]] [u, slope]
        A = np.block([[A, B[:, :1]], [np.zeros((1, n + 1))]])
        B = np.block([[B[:, 1:], np.zeros((n, 1))], [np.zeros((1, 1)), np.ones((1, 1))]])
    else:  # [u, w]: the force first, as the augmented form
        B = B[:, ::-1]
    Phi, Gam = _zoh(A, B, h)
    # One period at once: x ← Φ^s x + Σ_j Φ^(s−1−j) Γ_j drive_j (the drive of each physics step)
    powers = [np.linalg.matrix_power(Phi, steps - 1 - j) for j in range(steps)]
    period = np.linalg.matrix_power(Phi, steps)
    on_u = sum(P @ Gam[:, 0] for P in powers)  # the force (and, augmented, the slope) held over the period
    on_step = np.column_stack([P @ Gam[:, 1] for P in powers])
    x = np.zeros(len(A))
    queue = [0.0] * lag
    rows = []
    for k in range(ticks + 1):
        applied = queue[0] if lag else 0.0
        y = sys.C @ x[:n] + sys.D @ np.array([road(k * dt), applied])
        rows.append(y)
        u = 0.0 if controller is None else controller(y[:6])
        if lag:
            queue = queue[1:] + [u]
        else:
            applied = u
        if linear_road:
            x = period @ x + on_u * applied + on_step.sum(axis=1) * (road((k + 1) * dt) - road(k * dt)) / dt
        else:
            x = period @ x + on_u * applied + on_step @ road((k * steps + np.arange(steps) + 0.5) * h)
    return np.array(rows)


def _zoh(A, B, h):
    n, m = B.shape
    e = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    return e[:n, :n], e[:n, n:]


def test_engine_sine_below_the_gap_has_the_linear_models_gain_and_phase():
    """Method C's stepped sines on the MuJoCo rig against the continuous model simulated with the
    same road (held over each 0.5 ms physics step at its midpoint, as the engine's vibrator force):
    gain and phase fitted on the same window: what is left is MuJoCo's RK4 at h = 0.5 ms, whose
    error per step is O((ω h)⁵) on the fastest mode (the table, 46 Hz: ωh = 0.14); measured
    ≤ 1.3e-7 and 2e-5°, asked 1e-5 and 1e-3°. And both against the steady state G(jω) of
    linear_model, to the transient left after 6 s (measured ≤ 1.5e-3; 2 % asked)."""
    freqs, amplitude = (1.0, 4.0, 12.0), 1e-4
    configs = frequency.engine_configs({"run": {"method": "C"}}, freqs, amplitude, duration_s=6.0, fit_s=3.0)
    results = run_batch(configs, nthread=0)
    engine = frequency.engine_response(results, freqs, amplitude)
    sys = qcsim.linear_model()
    p = configs[0].rig
    for i, (config, result) in enumerate(zip(configs, results, strict=True)):
        assert not result.trajectory.diverged and np.max(np.abs(result.trajectory.columns["susp_m"])) < p.a_m
        rows = _hybrid(sys, config.make_road(), p, len(result.trajectory.columns["time_s"]) - 1)
        t = result.trajectory.columns["time_s"]
        keep = t >= config.transient_s - 1e-9
        for y in frequency.OUTPUTS:
            mine = frequency._phasor(t[keep], rows[keep, sys.output_labels.index(frequency.COLUMNS[y])], freqs[i])
            ratio = engine[y][i] * amplitude / mine
            assert abs(abs(ratio) - 1) < 1e-5 and abs(np.degrees(np.angle(ratio))) < 1e-3, (freqs[i], y, ratio)
            steady = complex(sys[[frequency.COLUMNS[y]], ["w_m"]](2j * np.pi * freqs[i]))
            assert abs(engine[y][i] / steady - 1) < 0.02, (freqs[i], y)


def test_closed_loop_model_is_the_stability_reports_loop():
    from qcsim.sim.design import stability_report

    for design in ("discrete", "continuous"):
        config = qcsim.config({"run": {"method": "B"}, "controller": {"design": design}})
        radius = np.max(np.abs(control.poles(qcsim.closed_loop_model(config))))
        report = stability_report(config.rig, config.control, variants=(design,), loops=("3dof",))
        assert radius == pytest.approx(report[design]["3dof"]["spectral_radius"], rel=1e-12)
    assert np.max(np.abs(control.poles(qcsim.closed_loop_model({"run": {"method": "B"}})))) < 1  # the default's


class LowPassSkyhook:
    """A test double of a linear plug-in: skyhook on a low-passed body velocity plus a little body
    acceleration, u = −c·ξ − m·z̈1, ξ[k+1] = a ξ + (1 − a) ż1; its linear_form says the same."""

    signal_names = ()

    def __init__(self, plant, c_Ns_per_m=400.0, a=0.5, m_kg=2.0):
        self.c, self.a, self.m = c_Ns_per_m, a, m_kg
        self.reset()

    def reset(self):
        self.xi = 0.0

    def __call__(self, y):
        u = -self.c * self.xi - self.m * y.acc_z1_m_per_s2
        self.xi = self.a * self.xi + (1 - self.a) * y.vel_z1_m_per_s
        return u

    def signals(self):
        return ()

    def linear_form(self):
        return (np.array([[self.a]]), np.array([[0, 1 - self.a, 0, 0, 0, 0]]), np.array([[-self.c]]),
                np.array([[-self.m, 0, 0, 0, 0, 0]]))


class StaticSkyhook(LowPassSkyhook):
    """u = −c·ż1, a static gain (Ac, Bc, Cc of size 0)."""

    def __call__(self, y):
        return -self.c * y.vel_z1_m_per_s

    def linear_form(self):
        return np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((1, 0)), np.array([[0, -self.c, 0, 0, 0, 0]])


def _as_measurement(y):
    return qcsim.Measurement(0.0, *map(float, y), 0.0)


@pytest.mark.parametrize("factory", [StaticSkyhook, LowPassSkyhook])
def test_a_linear_plug_in_closes_the_same_loop_as_its_run(factory):
    """closed_loop_model of a plug-in with linear_form against (1) a direct simulation of its loop
    with the road linear between the instants, the model's input (1e-9 of the peak), and (2) the engine's run of
    the plug-in itself on a 0.1 mm sine below the bump gap, against the direct simulation with the
    engine's road (RK4 at h = 0.5 ms: measured 4e-8 of the peak, 1e-6 asked). Measured: 2e-13 for (1)."""
    settings = {"run": {"duration_s": 3.0}, "road": {"kind": "sine", "amplitude_m": 1e-4, "frequency_hz": 3.0}}
    config = qcsim.config(settings, controller=factory)
    loop = qcsim.closed_loop_model(config)
    assert np.max(np.abs(control.poles(loop))) < 1
    p, road = config.rig, config.make_road()
    ticks = round(3.0 / p.control_period_s)
    law = factory(None)
    held = _hybrid(qcsim.linear_model(config), road, p, ticks, lambda y: law(_as_measurement(y)), linear_road=True)
    t = np.arange(ticks + 1) * p.control_period_s
    model = control.forced_response(loop, T=t, U=np.array([road(v) for v in t])).outputs
    names = loop.output_labels
    for name in ("acc_z1_m_per_s2", "z1_m", "susp_m", "tire_m", "u_applied_N"):
        a, b = model[names.index(name)], held[:, names.index(name)]
        assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(b)), name
    run = qcsim.run(settings, controller=factory)
    law = factory(None)
    direct = _hybrid(qcsim.linear_model(config), road, p, ticks, lambda y: law(_as_measurement(y)))
    assert np.max(np.abs(run.trajectory["susp_m"])) < p.a_m
    for name in ("acc_z1_m_per_s2", "z1_m", "susp_m", "tire_m", "u_applied_N"):
        a, b = run.trajectory[name], direct[:, names.index(name)]
        assert np.max(np.abs(a - b)) < 1e-6 * np.max(np.abs(b)), name


def test_margins_are_where_the_loop_turns_unstable():
    """B's gain margin: the loop closed through k·L is stable below k = GM and not above (±1 %);
    at the gain crossover |L| = 1 and 180° + ∠L is the phase margin."""
    from qcsim.sim import linear

    loop = linear.sampled_loop(qcsim.config({"run": {"method": "B"}}))
    m = linear.margins(loop)
    L = linear.loop_transfer(loop)
    assert np.max(np.abs(control.poles(control.feedback(L, 1)))) == pytest.approx(loop.spectral_radius, rel=1e-9)
    for k, stable in ((0.99, True), (1.01, False)):
        radius = np.max(np.abs(control.poles(control.feedback(k * m["gain_margin"] * L, 1))))
        assert bool(radius < 1) is stable, k
    h = L(np.exp(2j * np.pi * m["gain_crossover_hz"] * loop.dt_s))
    assert abs(h) == pytest.approx(1, abs=1e-6)
    assert (180 + np.degrees(np.angle(h)) + 180) % 360 - 180 == pytest.approx(m["phase_margin_deg"], abs=1e-4)
    # every crossing of a dense scan up to the Nyquist frequency: none with a smaller margin
    f = np.linspace(0.0, 0.5 / loop.dt_s, 4001)[:-1]
    z = np.exp(2j * np.pi * f * loop.dt_s)
    H = control.frd(L, 2 * np.pi * f).frdata[0, 0]  # python-control's own evaluation of L(e^{jωΔt})
    assert H[[0, 1000]] == pytest.approx([complex(L(z[0])), complex(L(z[1000]))], rel=1e-9)
    crossing = np.flatnonzero(np.diff(np.sign(np.abs(H) - 1)))
    pm = (180 + np.degrees(np.angle(H[crossing])) + 180) % 360 - 180
    assert len(crossing) >= 1 and np.min(np.abs(pm)) > abs(m["phase_margin_deg"]) - 1.0  # the scan's 0.0125 Hz
    real_negative = np.flatnonzero((np.diff(np.sign(H.imag)) != 0) & (H.real[:-1] < 0))
    assert np.all(-1 / H.real[real_negative] > m["gain_margin"] * 0.999)
    assert linear.margins(linear.sampled_loop(qcsim.config({"run": {"method": "C"}}))) is None


class NotLinear(StaticSkyhook):
    linear_form = None


class BadForm(StaticSkyhook):
    def linear_form(self):
        return np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((1, 0)), np.zeros((1, 5))


@pytest.mark.parametrize("call, name", [
    (lambda: qcsim.closed_loop_model({"run": {"method": "A"}}), "'A'"),
    (lambda: qcsim.closed_loop_model(controller=NotLinear), "NotLinear"),
    (lambda: qcsim.closed_loop_model(controller=BadForm), "BadForm"),
    (lambda: qcsim.linear_model({"rig": {"m1_kg": -1.0}}), "rig.m1_kg"),
    (lambda: qcsim.linear_model({"run": {"nonsense": 1}}), "nonsense"),
    (lambda: qcsim.linear_model(dof=4), "dof"),
    (lambda: qcsim.closed_loop_model({"run": {"method": "B"}}, dof=True), "dof"),
])
def test_bad_settings_and_methods_are_one_line(call, name):
    with pytest.raises(QcsimInputError) as e:
        call()
    assert name in str(e.value) and "\n" not in str(e.value)


def test_frequency_response_model_is_the_closed_loop_models_with_the_exact_sine():
    """frequency-response's sampled-loop model has the closed loop's M and output rows, with the
    sine's exact effect over each period for the road's column; the StateSpace takes the road as
    linear between the samples, which for a sine errs by (ωΔt)²/12 (1.2 times asked)."""
    config = qcsim.config({"run": {"method": "B"}})
    sys = qcsim.closed_loop_model(config)
    dt = config.rig.control_period_s
    freqs = (2.0, 5.0, 10.0)
    model = frequency.model_response(config.rig, config, freqs)
    for i, f in enumerate(freqs):
        for y in frequency.OUTPUTS:
            mine = complex(sys[[frequency.COLUMNS[y]], ["w_m"]](np.exp(2j * np.pi * f * dt)))
            assert abs(model[y][i] / mine - 1) < 1.2 * (2 * np.pi * f * dt) ** 2 / 12, (f, y)


@pytest.mark.slow
def test_frequency_response_reports_margins_phase_and_progress():
    """One short stepped sine of B and C: the document carries B's margins (C has no loop), the JSON
    too, the figure a phase row, and the progress bar counts every stepped sine."""
    import json

    from qcsim.sim import linear

    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    doc = frequency.frequency_response(["B", "C"], frequencies_hz=(4.0,), engine_duration_s=3.0, engine_fit_s=1.0,
                                       progress=bar)
    assert bar.n == 2
    expected = linear.margins(linear.sampled_loop(qcsim.config({"run": {"method": "B"}})))
    assert doc["margins"] == {"B": expected, "C": None} and expected["gain_margin"] > 1
    written = json.loads(json.dumps(frequency.as_document(doc)))
    assert written["margins"]["B"] == pytest.approx(expected) and written["margins"]["C"] is None
    fig = frequency.plot(doc)
    phases = [ax for ax in fig.axes if ax.get_ylabel() == "phase [°]"]
    assert len(phases) == len(frequency.OUTPUTS) and all(len(ax.lines) == 4 for ax in phases)


@pytest.mark.parametrize("method, controller", [("B", {}), ("D", {"switch_gain_N": 0.0})])
def test_closed_loop_model_against_the_engine(method, controller):
    """B's loop, and D's linear part (D run with switch_gain_N = 0), simulated from the model with
    the road as sampled against the engine's run on a 0.1 mm, 1.5 Hz sine below the bump gap: the
    model's road is linear between the samples, the engine's moves every physics step, which costs
    (ωΔt)²/12 = 7e-4 on the sine and more on its fade-in's transient; measured ≤ 0.35 % of the
    peak, 1 % asked."""
    settings = {"run": {"method": method, "duration_s": 4.0, "transient_s": 1.0}, "controller": controller,
                "road": {"kind": "sine", "amplitude_m": 1e-4, "frequency_hz": 1.5}}
    config = qcsim.config(settings)
    run = qcsim.run(settings)
    loop = qcsim.closed_loop_model(config)
    t = run.trajectory["time_s"]
    model = control.forced_response(loop, T=t, U=config.make_road()(t)).outputs
    assert np.max(np.abs(run.trajectory["susp_m"])) < config.rig.a_m
    for name in ("acc_z1_m_per_s2", "z1_m", "susp_m", "tire_m", "u_applied_N"):
        engine = run.trajectory[name]
        assert np.max(np.abs(model[loop.output_labels.index(name)] - engine)) < 0.01 * np.max(np.abs(engine)), name


def test_frequency_response_models_a_linear_plug_in():
    """A plug-in with linear_form has frequency-response's model (its closed loop's response to the
    exact sine) and margins; one without has neither, as A and D."""
    from qcsim.sim import linear

    spec = "test_linear_model:LowPassSkyhook"
    config = qcsim.config({"run": {"method": spec}})
    assert frequency._model_loop(config) is not None
    assert frequency._model_loop(qcsim.config({"run": {"method": "test_linear_model:NotLinear"}})) is None
    assert frequency._model_loop(qcsim.config({"run": {"method": "D"}})) is None
    loop = linear.sampled_loop(config)
    model = frequency.model_response(config.rig, config, [2.0, 8.0], loop)
    sys = qcsim.closed_loop_model(config)
    held = complex(sys[["susp_m"], ["w_m"]](np.exp(2j * np.pi * 2.0 * config.rig.control_period_s)))
    assert abs(model["susp"][0] / held - 1) < 1.2 * (2 * np.pi * 2.0 * config.rig.control_period_s) ** 2 / 12
    assert linear.margins(loop)["gain_margin"] > 1
