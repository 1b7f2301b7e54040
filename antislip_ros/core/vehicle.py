"""The four-axle disc-braked coach of the paper (sections 2 and 4), batched over runs.

Bodies in longitudinal translation: car body, two bogie frames, four wheelsets; wheelset rotation.
Axle-box guidance ``F_guid`` (spring and damper, wheelset to bogie frame) and the bogie-to-body
connection likewise; quasi-static load transfer between axles from the longitudinal forces and
inertia; the vertical wheel-load fluctuation ``F_n(t)`` from track unevenness as a seeded spatial
random process; running resistance; an optional coupler force from neighbouring vehicles.

Integration per substep ``h``: the wheelset slip ``s = v - R*omega`` is integrated implicitly
(backward Euler, Newton on the stiff creep force), the rest by semi-implicit Euler. A wheel whose
angular speed would cross zero is locked: it is held by static disc friction, at exactly zero
speed, until the creep moment exceeds the holding moment (no chatter, no reverse rotation).

Axles are numbered 1..4 in the running direction (index 0 leads). The track coordinate ``x`` is
the position of the car-body centre; it is 0 when braking starts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .adhesion import adhesion_peak, creep_force
from .params import BAR, G, Spec
from .pneumatics import AxleCylinders
from .tribology import TribologyGrid, correlated_normals

SEED_STREAM_LOAD = 0
"""Child index of a run's SeedSequence used for the wheel-load fluctuation."""

BOGIE_OF_AXLE = np.array([0, 0, 1, 1])
BODY_SIGN = 0.5 * np.array([1.0, 1.0, -1.0, -1.0])
"""Share of the load transferred between the bogies that each axle takes."""
BOGIE_SIGN = np.array([1.0, -1.0, 1.0, -1.0])
"""Sign of the load transferred inside a bogie at each axle."""
NEWTON_ITERATIONS = 1
CROSSING_ITERATIONS = 6

VEHICLE_SPECS = {
    "m_body": Spec("kg", 35200.0, 5000.0, 80000.0,
                   "48 t loaded UIC-Z1 coach (REFERENCE-DATA: 45 to 50 t) less two 3.2 t bogie frames and "
                   "four 1.6 t wheelsets", "car-body mass"),
    "m_bogie": Spec("kg", 3200.0, 500.0, 10000.0, "typical bogie frame with equipment, without wheelsets",
                    "bogie-frame mass"),
    "m_wheelset": Spec("kg", 1600.0, 500.0, 4000.0, "REFERENCE-DATA: 1.4 to 1.9 t", "wheelset mass"),
    "J_wheelset": Spec("kg m^2", 110.0, 20.0, 500.0,
                       "derived: two wheels of 380 kg with 60 % of their mass at R (2*0.6*380*0.46^2 = 96.5), "
                       "two discs of 115 kg, outer radius 0.32 m (2*0.5*115*0.32^2 = 11.8), axle 1.3",
                       "polar moment of inertia of a wheelset with its discs"),
    "wheel_radius": Spec("m", 0.46, 0.3, 0.6, "REFERENCE-DATA: 920 mm new wheel", "wheel radius R"),
    "axle_spacing": Spec("m", 2.5, 1.5, 3.5, "typical passenger bogie wheelbase", "axle distance in a bogie"),
    "bogie_distance": Spec("m", 19.0, 5.0, 25.0, "UIC-Z1 coach: 19 m between bogie centres",
                           "bogie-centre distance"),
    "h_body": Spec("m", 1.8, 0.5, 3.0, "typical car-body centre of gravity above rail", "car-body CoG height"),
    "h_secondary": Spec("m", 0.9, 0.3, 1.5, "typical traction-rod height above rail",
                        "height of the bogie-to-body longitudinal connection"),
    "h_bogie": Spec("m", 0.6, 0.3, 1.2, "typical bogie-frame CoG above rail", "bogie-frame CoG height"),
    "k_guidance": Spec("N/m", 1.0e7, 1e5, 1e9, "typical rubber axle-box guidance, 5 to 20 MN/m",
                       "longitudinal guidance stiffness per wheelset"),
    "c_guidance": Spec("N s/m", 2.5e4, 0.0, 1e6, "about 10 % of critical damping with the wheelset mass",
                       "longitudinal guidance damping per wheelset"),
    "k_secondary": Spec("N/m", 5.0e6, 1e5, 1e9, "typical traction-rod stiffness", "bogie-to-body stiffness"),
    "c_secondary": Spec("N s/m", 5.0e4, 0.0, 1e6, "typical traction-rod damping", "bogie-to-body damping"),
    "resistance_c0": Spec("1", 1.5e-3, 0.0, 0.01, "typical coach rolling resistance 1.5 N/kN",
                          "constant specific running resistance"),
    "resistance_c2": Spec("s^2/m^2", 2.5e-6, 0.0, 1e-4,
                          "typical: gives 3.4 N/kN at 100 km/h with c0 (Sauthoff-type coach formulas: 3 to 4 N/kN)",
                          "quadratic specific running resistance"),
    "load_sigma": Spec("1", 0.05, 0.0, 0.3, "typical dynamic wheel-load variation on good track, 5 to 10 %",
                       "relative standard deviation of the wheel-load fluctuation F_n(t)"),
    "load_correlation_length": Spec("m", 2.0, 0.1, 50.0,
                                    "typical track-unevenness wavelengths of 1 to 10 m",
                                    "correlation length of the wheel-load fluctuation along the track"),
}


def _design_clamp_gain() -> float:
    """Pad clamp force per Pa above the return-spring pressure giving ``DESIGN_DECELERATION`` on dry rail."""
    v = {k: s.default for k, s in VEHICLE_SPECS.items()}
    mass = v["m_body"] + 2 * v["m_bogie"] + 4 * v["m_wheelset"]
    inertia_mass = 4 * v["J_wheelset"] / v["wheel_radius"] ** 2
    moment = (mass + inertia_mass) * DESIGN_DECELERATION * v["wheel_radius"] / 4
    faces = 2 * DISCS_PER_AXLE
    return moment / (faces * PAD_FRICTION * FRICTION_RADIUS * (3.8 * BAR - RETURN_PRESSURE))


DESIGN_DECELERATION = 1.1
DISCS_PER_AXLE = 2
PAD_FRICTION = 0.35
FRICTION_RADIUS = 0.25
RETURN_PRESSURE = 0.2 * BAR

BRAKE_SPECS = {
    "pad_friction": Spec("1", PAD_FRICTION, 0.1, 0.6, "REFERENCE-DATA: organic pads about 0.35 (typical)",
                         "pad-to-disc friction coefficient"),
    "friction_radius": Spec("m", FRICTION_RADIUS, 0.1, 0.4, "REFERENCE-DATA: about 0.25 m", "disc friction radius r"),
    "discs_per_axle": Spec("1", DISCS_PER_AXLE, 1, 4, "REFERENCE-DATA: two axle-mounted discs", "discs per axle",
                           integer=True),
    "return_pressure": Spec("Pa", RETURN_PRESSURE, 0.0, 1.0 * BAR,
                            "typical cylinder return-spring pressure", "pressure below which the pads do not clamp"),
    "clamp_gain": Spec("N/Pa", round(_design_clamp_gain(), 6), 1e-3, 1.0,
                       "derived: the rigging (cylinder area times lever ratio and efficiency) that gives "
                       f"{DESIGN_DECELERATION} m/s^2 on dry rail at 3.8 bar with all masses and the rotating "
                       "inertia of the default coach (REFERENCE-DATA target 1.0 to 1.2 m/s^2)",
                       "pad clamp force per face per Pa of cylinder pressure above the return pressure"),
    "static_hold": Spec("1", 1.0, 1.0, 1.5, "static disc friction taken equal to kinetic (conservative)",
                        "holding moment of a stopped disc over its kinetic friction moment"),
}


@dataclass
class Observation:
    """The coach's state at a control instant (arrays over runs, axles last)."""

    t: float
    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    creepage: np.ndarray
    ang_acc: np.ndarray
    p_cyl: np.ndarray
    axle_x: np.ndarray
    wheel_load: np.ndarray
    mu_used: np.ndarray
    mu_peak: np.ndarray
    nu_peak: np.ndarray
    locked: np.ndarray
    stopped: np.ndarray
    stop_time: np.ndarray
    stop_x: np.ndarray


class Coach:
    """State and step of a batch of ``n_runs`` independent coaches."""

    def __init__(self, scenario, grid: TribologyGrid, seeds, track_energy: bool = True):
        vp, bp = scenario.vehicle, scenario.brake
        n = len(seeds)
        self.grid = grid
        self.n = n
        self.R = vp["wheel_radius"]
        self.m_c, self.m_b, self.m_w, self.J = vp["m_body"], vp["m_bogie"], vp["m_wheelset"], vp["J_wheelset"]
        self.mass = self.m_c + 2 * self.m_b + 4 * self.m_w
        self.m_eff = 1.0 / (1.0 / self.m_w + self.R ** 2 / self.J)
        self.vp = vp
        half_l, half_s = vp["bogie_distance"] / 2, vp["axle_spacing"] / 2
        self.axle_offset = np.array([half_l + half_s, half_l - half_s, -half_l + half_s, -half_l - half_s])
        self.q_static = G * (self.m_c / 4 + self.m_b / 2 + self.m_w)
        self.moment_per_pa = (2 * bp["discs_per_axle"] * bp["pad_friction"] * bp["friction_radius"]
                              * bp["clamp_gain"])
        self.return_pressure = bp["return_pressure"]
        self.static_hold = bp["static_hold"]
        self.contact = scenario.adhesion["contact_stiffness_N"]
        self.v_min = scenario.adhesion["v_min"]
        self.resistance = (vp["resistance_c0"], vp["resistance_c2"])
        self.coupler = (np.asarray(scenario.coupler["time_s"], float), np.asarray(scenario.coupler["force_N"], float))
        self.cylinders = AxleCylinders(scenario.cylinder, (n, 4))
        self.load_field = self._load_field(scenario.track, vp, seeds)
        self.substeps = scenario.run["substeps"]

        v0 = scenario.run["v0"]
        self.t = 0.0
        self.x_c = np.zeros(n)
        self.v_c = np.full(n, v0)
        self.d_b = np.zeros((n, 2))
        self.v_b = np.full((n, 2), v0)
        self.d_w = np.zeros((n, 4))
        self.v_w = np.full((n, 4), v0)
        self.omega = np.full((n, 4), v0 / self.R)
        self.locked = np.zeros((n, 4), bool)
        self.stopped = np.zeros(n, bool)
        self.stop_time = np.full(n, np.nan)
        self.stop_x = np.full(n, np.nan)
        self.a_c = np.zeros(n)
        self.a_b = np.zeros((n, 2))
        self.a_w = np.zeros((n, 4))
        self.force = np.zeros((n, 4))
        self.wheel_load = np.full((n, 4), self.q_static)
        self.omega_prev = self.omega.copy()
        self.ang_acc = np.zeros((n, 4))
        self.track_energy = track_energy
        """Account the energy dissipated (disc, creep, resistance, damping) and the coupler's work."""
        self.energy = {k: np.zeros(n) for k in ("disc", "creep", "resistance", "damping", "coupler")}
        self.initial_kinetic = self.kinetic_energy()

    # --- set-up -------------------------------------------------------------------------------
    @staticmethod
    def _load_field(track, vp, seeds):
        dx = track["grid_step_m"]
        n = int(np.floor((track["end_m"] - track["start_m"]) / dx)) + 1
        rho = float(np.exp(-dx / vp["load_correlation_length"]))
        z = correlated_normals(seeds, SEED_STREAM_LOAD, n, 1, rho)[..., 0]
        return TribologyGrid(track["start_m"], dx, ("load",), (1.0 + vp["load_sigma"] * z)[..., None])

    # --- quantities -----------------------------------------------------------------------------
    def axle_positions(self):
        return self.x_c[:, None] + self.axle_offset - self.d_b[:, BOGIE_OF_AXLE] - self.d_w

    def kinetic_energy(self):
        return 0.5 * (self.m_c * self.v_c ** 2 + self.m_b * (self.v_b ** 2).sum(1)
                      + self.m_w * (self.v_w ** 2).sum(1) + self.J * (self.omega ** 2).sum(1))

    def spring_energy(self):
        vp = self.vp
        return 0.5 * (vp["k_guidance"] * (self.d_w ** 2).sum(1) + vp["k_secondary"] * (self.d_b ** 2).sum(1))

    def brake_moment(self):
        """Kinetic disc friction moment M_f at the cylinder pressures [N m]."""
        return self.moment_per_pa * np.maximum(self.cylinders.p - self.return_pressure, 0.0)

    def _wheel_loads(self):
        """Quasi-static axle loads: static share, load transfer, and the unevenness fluctuation.

        Evaluated once per control period from the latest accelerations and traction-rod forces.
        """
        vp = self.vp
        f_sec = vp["k_secondary"] * self.d_b + vp["c_secondary"] * (self.v_c[:, None] - self.v_b)
        body = -self.m_c * self.a_c * (vp["h_body"] - vp["h_secondary"]) / vp["bogie_distance"]
        a_w = self.a_w.reshape(-1, 2, 2).sum(2)
        bogie = (f_sec * vp["h_secondary"] - self.m_b * self.a_b * vp["h_bogie"]
                 - self.m_w * a_w * self.R) / vp["axle_spacing"]
        transfer = body[:, None] * BODY_SIGN + bogie[:, BOGIE_OF_AXLE] * BOGIE_SIGN
        return self.q_static * self.load_field.sample(self.axle_positions())[..., 0] + transfer

    # --- the step ---------------------------------------------------------------------------
    def _solve_slip(self, s0, accel, m, v_ref, load, p, guess):
        """Backward Euler for the slip: s = s0 + h*(accel - F(s)/m); returns (s, F(s)).

        One Newton step from ``guess``; the force at the iterate is carried to the root by its
        tangent (second-order small). Where the step crosses zero slip, across the creep curve's
        steep middle, the tangent of the saturated branch is no guide: those elements restart from
        zero slip and iterate to convergence (elementwise, so a batch gives what single runs give).
        """
        s, f = self._newton(s0, accel, m, v_ref, load, p, guess, NEWTON_ITERATIONS)
        crossing = (s * guess < 0.0) & (np.abs(guess) > 0.0)
        if crossing.any():
            s_c, f_c = self._newton(s0, accel, m, v_ref, load, p, np.zeros_like(s), CROSSING_ITERATIONS)
            s, f = np.where(crossing, s_c, s), np.where(crossing, f_c, f)
        return s, f

    def _newton(self, s0, accel, m, v_ref, load, p, s, iterations):
        h = self.h
        for _ in range(iterations):
            f, df = creep_force(s, v_ref, load, p, self.contact)
            step = (s - s0 - h * (accel - f / m)) / (1.0 + h * df / m)
            s = s - step
        return s, f - df * step

    def _account(self, h, held, f, m_f, omega, v_w, v_b, v_c, v_rel_w, v_rel_b, f_res, coupler):
        """Energy bookkeeping of a substep with its mean velocities (exact for the kinetic energy)."""
        vp, R, J = self.vp, self.R, self.J
        # the moment the disc really exerted: kinetic M_f while turning, the holding moment otherwise
        m_b = np.where(held, R * f + J * self.omega / h, m_f)
        omega_mean = 0.5 * (self.omega + omega)
        v_w_mean = 0.5 * (self.v_w + v_w)
        v_c_mean = 0.5 * (self.v_c + v_c)
        vb_mean = 0.5 * (self.v_b + v_b)
        rel_w_mean = vb_mean[:, BOGIE_OF_AXLE] - v_w_mean
        rel_b_mean = v_c_mean[:, None] - vb_mean
        energy = self.energy
        energy["disc"] += h * (m_b * omega_mean).sum(1)
        energy["creep"] += h * (f * (v_w_mean - R * omega_mean)).sum(1)
        energy["resistance"] += h * f_res * v_c_mean
        energy["damping"] += h * ((vp["c_guidance"] * v_rel_w * rel_w_mean).sum(1)
                                  + (vp["c_secondary"] * v_rel_b * rel_b_mean).sum(1))
        energy["coupler"] += h * coupler * v_c_mean

    def _substep(self, command, p_h):
        vp, h, R, J = self.vp, self.h, self.R, self.J
        axle_x = self.axle_positions()
        p = self.grid.sample(axle_x)
        v_rel_w = self.v_b[:, BOGIE_OF_AXLE] - self.v_w
        f_guid = vp["k_guidance"] * self.d_w + vp["c_guidance"] * v_rel_w
        v_rel_b = self.v_c[:, None] - self.v_b
        f_sec = vp["k_secondary"] * self.d_b + vp["c_secondary"] * v_rel_b
        load = self.wheel_load
        m_f = self.brake_moment()
        v_ref = np.maximum(np.abs(self.v_w), self.v_min)

        # A locked wheel stays locked while the disc holds the creep moment at full sliding.
        slip0 = self.v_w - R * self.omega
        held = self.locked
        if held.any():
            f_slide = creep_force(self.v_w, v_ref, load, p, self.contact, derivative=False)
            held = held & (R * f_slide <= self.static_hold * m_f)
            s0 = np.where(held, self.v_w, slip0)
            accel = f_guid / self.m_w + np.where(held, 0.0, R * m_f / J)
            m = np.where(held, self.m_w, self.m_eff)
        else:
            s0, accel, m = slip0, f_guid / self.m_w + R * m_f / J, self.m_eff
        s, f = self._solve_slip(s0, accel, m, v_ref, load, p, slip0)
        omega = np.where(held, 0.0, self.omega + h * (R * f - m_f) / J)
        locking = omega < 0.0
        if locking.any():
            held = held | locking
            s_l, f_l = self._solve_slip(self.v_w, f_guid / self.m_w, self.m_w, v_ref, load, p, self.v_w)
            f = np.where(locking, f_l, f)
            omega = np.where(locking, 0.0, omega)
        v_w = self.v_w + h * (f_guid - f) / self.m_w

        a_b = (f_sec - f_guid.reshape(-1, 2, 2).sum(2)) / self.m_b
        v_b = self.v_b + h * a_b
        t_coupler, f_coupler = self.coupler
        coupler = float(np.interp(self.t, t_coupler, f_coupler)) if t_coupler.size else 0.0
        c0, c2 = self.resistance
        f_res = np.where(self.v_c > 0.0, self.mass * G * (c0 + c2 * self.v_c ** 2), 0.0)
        a_c = (coupler - f_res - f_sec.sum(1)) / self.m_c
        v_c = self.v_c + h * a_c

        if self.track_energy:
            self._account(h, held, f, m_f, omega, v_w, v_b, v_c, v_rel_w, v_rel_b, f_res, coupler)

        stopping = (v_c <= 0.0) & ~self.stopped
        if stopping.any():
            frac = np.where(stopping, self.v_c / np.maximum(self.v_c - v_c, 1e-12), 1.0)
            self.stop_time = np.where(stopping, self.t + frac * h, self.stop_time)
            self.stop_x = np.where(stopping, self.x_c + 0.5 * self.v_c * frac * h, self.stop_x)
            self.stopped = self.stopped | stopping
        self.a_w = (v_w - self.v_w) / h
        self.a_b, self.a_c = a_b, a_c
        self.d_w = self.d_w + h * (v_b[:, BOGIE_OF_AXLE] - v_w)
        self.d_b = self.d_b + h * (v_c[:, None] - v_b)
        self.x_c = np.where(stopping, self.stop_x, self.x_c + h * v_c)
        self.v_w, self.v_b, self.v_c = v_w, v_b, v_c
        self.omega, self.locked, self.force = omega, held, f
        self.cylinders.advance(command, p_h[:, None], h)
        self.t += h

    _STATE = ("x_c", "v_c", "d_b", "v_b", "d_w", "v_w", "omega", "locked", "a_c", "a_b", "a_w", "force")

    def _freeze(self, rows):
        """Copies of the state of the runs in ``rows`` (they have stopped and must not move on)."""
        saved = {k: getattr(self, k)[rows].copy() for k in self._STATE}
        saved["energy"] = {k: e[rows].copy() for k, e in self.energy.items()}
        saved["p"] = self.cylinders.p[rows].copy()
        saved["air"] = (self.cylinders.vented_free_air_l[rows].copy(), self.cylinders.refill_free_air_l[rows].copy())
        return saved

    def _restore(self, rows, saved):
        for k in self._STATE:
            getattr(self, k)[rows] = saved[k]
        for k, e in self.energy.items():
            e[rows] = saved["energy"][k]
        self.cylinders.p[rows] = saved["p"]
        self.cylinders.vented_free_air_l[rows], self.cylinders.refill_free_air_l[rows] = saved["air"]

    def advance(self, command, p_h, dt):
        """Advance one control period ``dt`` with cylinder ``command`` (runs, 4) and ``p_h`` (runs,) [Pa].

        Runs that have come to a standstill stay frozen at their stopping state.
        """
        self.h = dt / self.substeps
        self.omega_prev = self.omega.copy()
        self.wheel_load = np.where(self.stopped[:, None], self.wheel_load, self._wheel_loads())
        command, p_h = np.asarray(command, float), np.asarray(p_h, float)
        for _ in range(self.substeps):
            rows = np.flatnonzero(self.stopped)
            saved = self._freeze(rows) if rows.size else None
            self._substep(command, p_h)
            if saved is not None:
                self._restore(rows, saved)
        self.ang_acc = (self.omega - self.omega_prev) / dt

    def observe(self, with_peak: bool = True) -> Observation:
        """The state at the current instant; ``with_peak`` adds the local adhesion peak (costly)."""
        axle_x = self.axle_positions()
        v_ref = np.maximum(np.abs(self.v_w), self.v_min)
        creepage = np.where(self.locked & (np.abs(self.v_w) > self.v_min), -1.0,
                            (self.R * self.omega - self.v_w) / v_ref)
        if with_peak:
            mu_peak, nu_peak = adhesion_peak(self.v_w, self.wheel_load, self.grid.sample(axle_x),
                                             self.contact, self.v_min)
        else:
            mu_peak = nu_peak = np.full_like(creepage, np.nan)
        return Observation(
            t=self.t, x=self.x_c.copy(), v=self.v_c.copy(), omega=self.omega.copy(), creepage=creepage,
            ang_acc=self.ang_acc.copy(), p_cyl=self.cylinders.p.copy(), axle_x=axle_x,
            wheel_load=self.wheel_load.copy(), mu_used=self.force / self.wheel_load,
            mu_peak=mu_peak, nu_peak=nu_peak, locked=self.locked.copy(), stopped=self.stopped.copy(),
            stop_time=self.stop_time.copy(), stop_x=self.stop_x.copy())
