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

:class:`Coach` holds the state and the set-up; the step and the observation are the compiled
kernels of :mod:`.coach_kernel`, which update the state arrays in place.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import coach_kernel as kernel
from . import supply, valves
from .adhesion import PEAK_SEARCH, sliding_floor
from .faults import Faults
from .kernel import contiguous
from .params import BAR, G, Spec
from .pneumatics import FULL_BAR, P_ATM, P_FULL, AxleCylinders
from .recovery import RailCleaning
from .tribology import TribologyGrid, correlated_normals

ENERGY_TERMS = ("disc", "creep", "resistance", "damping", "coupler")
"""The energy accounts of a run, in the kernel's column order."""
SEED_STREAM_LOAD = 0
"""Child index of a run's SeedSequence used for the wheel-load fluctuation."""


VEHICLE_SPECS = {
    "m_body": Spec("kg", 35200.0, 5000.0, 80000.0,
                   "48 t loaded UIC-Z1 coach (typical, not verified: 45 to 50 t) less two 3.2 t "
                   "bogie frames and four 1.6 t wheelsets", "car-body mass"),
    "m_bogie": Spec("kg", 3200.0, 500.0, 10000.0,
                    "typical bogie frame with equipment, without wheelsets", "bogie-frame mass"),
    "m_wheelset": Spec("kg", 1600.0, 500.0, 4000.0, "typical (not verified): 1.4 to 1.9 t",
                       "wheelset mass"),
    "J_wheelset": Spec("kg m^2", 110.0, 20.0, 500.0,
                       "derived: two wheels of 380 kg with 60 % of their mass at R "
                       "(2*0.6*380*0.46^2 = 96.5), two discs of 115 kg, outer radius 0.32 m "
                       "(2*0.5*115*0.32^2 = 11.8), axle 1.3",
                       "polar moment of inertia of a wheelset with its discs"),
    "wheel_radius": Spec("m", 0.46, 0.3, 0.6, "typical (not verified): 920 mm new wheel",
                         "wheel radius R"),
    "axle_spacing": Spec("m", 2.5, 1.5, 3.5, "typical passenger bogie wheelbase",
                         "axle distance in a bogie"),
    "bogie_distance": Spec("m", 19.0, 5.0, 25.0, "UIC-Z1 coach: 19 m between bogie centres",
                           "bogie-centre distance"),
    "h_body": Spec("m", 1.8, 0.5, 3.0, "typical car-body centre of gravity above rail",
                   "car-body CoG height"),
    "h_secondary": Spec("m", 0.9, 0.3, 1.5, "typical traction-rod height above rail",
                        "height of the bogie-to-body longitudinal connection"),
    "h_bogie": Spec("m", 0.6, 0.3, 1.2, "typical bogie-frame CoG above rail",
                    "bogie-frame CoG height"),
    "k_guidance": Spec("N/m", 1.0e7, 1e5, 1e9, "typical rubber axle-box guidance, 5 to 20 MN/m",
                       "longitudinal guidance stiffness per wheelset"),
    "c_guidance": Spec("N s/m", 2.5e4, 0.0, 1e6,
                       "about 10 % of critical damping with the wheelset mass",
                       "longitudinal guidance damping per wheelset"),
    "k_secondary": Spec("N/m", 5.0e6, 1e5, 1e9, "typical traction-rod stiffness",
                        "bogie-to-body stiffness"),
    "c_secondary": Spec("N s/m", 5.0e4, 0.0, 1e6, "typical traction-rod damping",
                        "bogie-to-body damping"),
    "resistance_c0": Spec("1", 1.5e-3, 0.0, 0.01, "typical coach rolling resistance 1.5 N/kN",
                          "constant specific running resistance"),
    "resistance_c2": Spec("s^2/m^2", 2.5e-6, 0.0, 1e-4,
                          "typical: gives 3.4 N/kN at 100 km/h with c0 "
                          "(Sauthoff-type coach formulas: 3 to 4 N/kN)",
                          "quadratic specific running resistance"),
    "load_sigma": Spec("1", 0.05, 0.0, 0.3,
                       "typical dynamic wheel-load variation on good track, 5 to 10 %",
                       "relative standard deviation of the wheel-load fluctuation F_n(t)"),
    "load_correlation_length": Spec("m", 2.0, 0.1, 50.0,
                                    "typical track-unevenness wavelengths of 1 to 10 m",
                                    "correlation length of the wheel-load fluctuation along the "
                                    "track"),
}

DESIGN_DECELERATION = 1.1
DISCS_PER_AXLE = 2
PAD_FRICTION = 0.35
FRICTION_RADIUS = 0.25
RETURN_PRESSURE = 0.2 * BAR
_PAD_TYPICAL = ("typical (not verified): organic pads about 0.35 over the service speeds, a "
                "little higher near standstill and lower at high speed (the speed bands of UIC "
                "541-3 could not be reached); 0.35 at 100 km/h, the constant model's value")


def _design_clamp_gain() -> float:
    """Pad clamp force per Pa above the return-spring pressure that gives
    ``DESIGN_DECELERATION`` on dry rail."""
    v = {k: s.default for k, s in VEHICLE_SPECS.items()}
    mass = v["m_body"] + 2 * v["m_bogie"] + 4 * v["m_wheelset"]
    inertia_mass = 4 * v["J_wheelset"] / v["wheel_radius"] ** 2
    moment = (mass + inertia_mass) * DESIGN_DECELERATION * v["wheel_radius"] / 4
    faces = 2 * DISCS_PER_AXLE
    return moment / (faces * PAD_FRICTION * FRICTION_RADIUS * (P_FULL - RETURN_PRESSURE))


BRAKE_SPECS = {
    "pad_friction": Spec("1", PAD_FRICTION, 0.1, 0.6,
                         "typical (not verified): organic pads about 0.35",
                         "pad-to-disc friction coefficient"),
    "friction_radius": Spec("m", FRICTION_RADIUS, 0.1, 0.4, "typical (not verified): about 0.25 m",
                            "disc friction radius r"),
    "discs_per_axle": Spec("1", DISCS_PER_AXLE, 1, 4,
                           "typical (not verified): two axle-mounted discs", "discs per axle",
                           integer=True),
    "return_pressure": Spec("Pa", RETURN_PRESSURE, 0.0, 1.0 * BAR,
                            "typical cylinder return-spring pressure",
                            "pressure below which the pads do not clamp"),
    "clamp_gain": Spec("N/Pa", round(_design_clamp_gain(), 6), 1e-3, 1.0,
                       "derived: the rigging (cylinder area times lever ratio and efficiency) "
                       f"that gives {DESIGN_DECELERATION} m/s^2 on dry rail at {FULL_BAR} with "
                       "all masses and the rotating inertia of the default coach (target 1.0 to "
                       "1.2 m/s^2, typical, not verified)",
                       "pad clamp force per face per Pa of cylinder pressure above the return "
                       "pressure"),
    "static_hold": Spec("1", 1.0, 1.0, 1.5,
                        "static disc friction taken equal to kinetic (conservative)",
                        "holding moment of a stopped disc over its kinetic friction moment "
                        "(brake.pad_model: constant)"),
    "pad_friction_low": Spec("1", 0.38, 0.1, 0.6, _PAD_TYPICAL,
                             "pad-to-disc kinetic friction coefficient at standstill "
                             "(brake.pad_model: speed)"),
    "pad_friction_high": Spec("1", 0.32, 0.1, 0.6, _PAD_TYPICAL,
                              "pad-to-disc kinetic friction coefficient at brake.pad_speed and "
                              "above (brake.pad_model: speed)"),
    "pad_speed": Spec("m/s", 55.56, 1.0, 100.0,
                      "200 km/h, the top of the coach's speed range (typical, not verified)",
                      "speed at which the pads' friction reaches brake.pad_friction_high "
                      "(brake.pad_model: speed)"),
    "pad_friction_static": Spec("1", 0.40, 0.1, 0.9,
                                "typical (not verified): static friction of organic pads a "
                                "little above their kinetic friction at low speed",
                                "pad-to-disc static friction coefficient of a held disc "
                                "(brake.pad_model: speed)"),
}

PAD_MODELS = ("constant", "speed")
"""``brake.pad_model``: ``constant`` (the default) one friction coefficient, ``pad_friction``,
and a held disc's ``static_hold`` times its moment; ``speed`` a kinetic friction falling
linearly with the wheel's circumferential speed from ``pad_friction_low`` at standstill to
``pad_friction_high`` at ``pad_speed`` (constant beyond), and ``pad_friction_static`` for a held
disc (:func:`.coach_kernel.pad_moment`)."""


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
    withheld: np.ndarray | None = None
    """As the units read it (:meth:`.faults.Faults.sense`): (runs, 4), the axles whose unit
    does not get this state (None: every unit gets it)."""


class Coach:
    """State and step of a batch of ``n_runs`` independent coaches.

    State arrays, runs first: ``x_body``, ``v_body``, ``a_body`` (runs,) the car body;
    ``d_bogie``, ``v_bogie``, ``a_bogie`` (runs, 2) the bogie frames, ``d_bogie`` their
    displacement against the body; ``d_wheelset``, ``v_wheelset``, ``a_wheelset``, ``omega``
    (runs, 4) the wheelsets, ``d_wheelset`` their displacement against the bogie frame. Symbols:
    ``R`` wheel radius, ``M_f`` disc friction moment, ``F_guid`` guidance force, ``h`` substep.
    """

    def __init__(self, scenario, grid: TribologyGrid, seeds):
        vehicle, brake = scenario.vehicle, scenario.brake
        n_runs = len(seeds)
        self.brake = brake
        self.grid = grid
        self.vehicle = vehicle
        self.R = vehicle["wheel_radius"]
        self.m_body, self.m_bogie = vehicle["m_body"], vehicle["m_bogie"]
        self.m_wheelset, self.J_wheelset = vehicle["m_wheelset"], vehicle["J_wheelset"]
        self.mass = self.m_body + 2 * self.m_bogie + 4 * self.m_wheelset
        self.slip_mass = 1.0 / (1.0 / self.m_wheelset + self.R ** 2 / self.J_wheelset)
        """Mass of the slip equation of a turning wheelset (translation and rotation) [kg]."""
        half_l, half_s = vehicle["bogie_distance"] / 2, vehicle["axle_spacing"] / 2
        self.axle_offset = np.array([half_l + half_s, half_l - half_s,
                                     -half_l + half_s, -half_l - half_s])
        self.q_static = G * (self.m_body / 4 + self.m_bogie / 2 + self.m_wheelset)
        self.pad_speed_model = brake["pad_model"] == "speed"
        """Whether the pads' friction varies with speed (``brake.pad_model: speed``)."""
        friction = 1.0 if self.pad_speed_model else brake["pad_friction"]
        self.moment_per_pa = (2 * brake["discs_per_axle"] * friction
                              * brake["friction_radius"] * brake["clamp_gain"])
        self.return_pressure = brake["return_pressure"]
        self.static_hold = (brake["pad_friction_static"] / brake["pad_friction_low"]
                            if self.pad_speed_model else brake["static_hold"])
        """A held disc's moment over its kinetic moment at standstill."""
        self.sliding_floor = sliding_floor(scenario.adhesion)
        self.contact_stiffness = scenario.adhesion["contact_stiffness_N"]
        self.v_min = scenario.adhesion["v_min"]
        self.resistance = (vehicle["resistance_c0"], vehicle["resistance_c2"])
        self.coupler = (np.asarray(scenario.coupler["time_s"], float),
                        np.asarray(scenario.coupler["force_N"], float))
        self.cylinders = AxleCylinders(scenario.cylinder, (n_runs, 4))
        self.valves = scenario.valves
        self.solenoid = scenario.cylinder["model"] == "solenoid"
        """Whether the WSP valves are solenoids with orifice flow (:mod:`.valves`)."""
        self.supply = scenario.supply
        self.reservoir = scenario.supply["model"] == "reservoir"
        """Whether the cylinders fill from the auxiliary reservoir (:mod:`.supply`)."""
        self._demand = (scenario.run["demand_pressure"], scenario.run["demand_start"],
                        scenario.distributor["p_max"])
        self.load_field = self._load_field(scenario.track, vehicle, seeds)
        self.cleaning = (RailCleaning(scenario.recovery, scenario.track, n_runs)
                         if scenario.recovery["enabled"] else None)
        """The rail's memory of dissipated energy (adhesion recovery), None when switched off."""
        self.substeps = scenario.run["substeps"]
        self.h = scenario.run["dt"] / self.substeps
        """Integration substep [s]; :meth:`advance` sets it from its control period."""
        self._start_state(n_runs, scenario.run["v0"])
        self.faults = Faults(scenario.faults, n_runs, self.stuck)
        """The scenario's faults (:mod:`.faults`): what the units read, the stuck valves."""
        self.initial_kinetic = self.kinetic_energy()
        state = (self._runs, self._bogies, self._axles, self.locked, self.stopped, self._energy,
                 self._constants(), self.axle_offset)
        field, cleaning = self._field(grid), self._cleaning()
        self._advance_args = state + field + self._field(self.load_field) + cleaning
        """The arguments of :func:`.coach_kernel.advance_period` that stay the same."""
        self._observe_args = state + field + cleaning
        """The arguments of :func:`.coach_kernel.observe_axles` that stay the same."""
        self._no_coupler = np.zeros(self.substeps)
        self._lag_dt = self._lag_share = None

    def _start_state(self, n_runs, v0):
        """All bodies and wheels moving at ``v0`` [m/s] at ``x = 0``, springs relaxed.

        The state lives in three blocks (:data:`.coach_kernel.RUN_ROWS`, ``BOGIE_ROWS``,
        ``AXLE_ROWS``) that the kernels take whole; the attributes are views of their rows."""
        self.t = 0.0
        self._runs = np.zeros((len(kernel.RUN_ROWS), n_runs))
        self._bogies = np.zeros((len(kernel.BOGIE_ROWS), n_runs, 2))
        self._axles = np.zeros((len(kernel.AXLE_ROWS), n_runs, 4))
        (self.x_body, self.v_body, self.a_body, self.stop_time, self.stop_x, self.p_supply,
         self.supply_min, self.supply_recharge_l, self.supply_short_s) = self._runs
        self.d_bogie, self.v_bogie, self.a_bogie = self._bogies
        (self.d_wheelset, self.v_wheelset, self.a_wheelset, self.omega, self.ang_acc,
         self.f_creep, self.wheel_load, p_cyl, vented, refill, self.valve, self.valve_request,
         self.valve_since, self.stuck) = self._axles
        self.cylinders.hold_in(p_cyl, vented, refill)
        self.v_body[:] = v0
        self.v_bogie[:] = v0
        self.v_wheelset[:] = v0
        self.omega[:] = v0 / self.R
        self.stop_time[:] = np.nan
        self.stop_x[:] = np.nan
        self.p_supply[:] = self.supply_min[:] = (self.supply["initial_pressure"]
                                                 if self.reservoir else np.nan)
        self.wheel_load[:] = self.q_static
        self.locked = np.zeros((n_runs, 4), bool)
        self.stopped = np.zeros(n_runs, bool)
        self._energy = np.zeros((n_runs, len(ENERGY_TERMS)))
        self.energy = {k: self._energy[:, i] for i, k in enumerate(ENERGY_TERMS)}
        """Energy dissipated (disc, creep, resistance, damping) and coupler work per run [J],
        views of one array that the kernel updates."""

    # --- set-up -------------------------------------------------------------------------------
    @staticmethod
    def _load_field(track, vehicle, seeds):
        """Relative wheel load ``F_n / Q`` along the track, a seeded AR(1) field per run."""
        dx = track["grid_step_m"]
        n = int(np.floor((track["end_m"] - track["start_m"]) / dx)) + 1
        rho = float(np.exp(-dx / vehicle["load_correlation_length"]))
        z = correlated_normals(seeds, SEED_STREAM_LOAD, n, 1, rho)[..., 0]
        relative = (1.0 + vehicle["load_sigma"] * z)[..., None]
        return TribologyGrid(track["start_m"], dx, ("load",), relative)

    # --- quantities -----------------------------------------------------------------------------
    def kinetic_energy(self):
        """Kinetic energy of translation and wheelset rotation per run [J]."""
        return 0.5 * (self.m_body * self.v_body ** 2 + self.m_bogie * (self.v_bogie ** 2).sum(1)
                      + self.m_wheelset * (self.v_wheelset ** 2).sum(1)
                      + self.J_wheelset * (self.omega ** 2).sum(1))

    def spring_energy(self):
        """Energy stored in the guidance and traction-rod springs per run [J]."""
        vehicle = self.vehicle
        return 0.5 * (vehicle["k_guidance"] * (self.d_wheelset ** 2).sum(1)
                      + vehicle["k_secondary"] * (self.d_bogie ** 2).sum(1))

    def tribology_at(self, x):
        """The tribology vectors at the positions ``x`` (runs, axles), with the share of the
        contaminant the wheels have cleaned off removed (adhesion recovery)."""
        remaining = None if self.cleaning is None else self.cleaning.remaining(x)
        return self.grid.sample(x, remaining)

    # --- the step ---------------------------------------------------------------------------
    def _constants(self):
        vehicle, cylinder = self.vehicle, self.cylinders
        return np.array(kernel.Constants(
            self.R, self.J_wheelset, self.m_wheelset, self.m_bogie, self.m_body, self.mass,
            self.slip_mass, vehicle["k_guidance"], vehicle["c_guidance"],
            vehicle["k_secondary"], vehicle["c_secondary"], vehicle["h_body"],
            vehicle["h_secondary"], vehicle["h_bogie"], vehicle["bogie_distance"],
            vehicle["axle_spacing"], self.q_static, self.moment_per_pa, self.return_pressure,
            self.static_hold, self.contact_stiffness, self.v_min, *self.resistance,
            cylinder.vent_rate, cylinder.refill_rate, cylinder.litres_per_pa,
            float(self.solenoid), *self._valve_constants(), *self._supply_constants(),
            self.sliding_floor, *self._pad_constants()), dtype=float)

    def _pad_constants(self):
        """``pad_speed, pad_low, pad_high`` of :class:`.coach_kernel.Constants`."""
        if not self.pad_speed_model:
            return 0.0, 0.0, 0.0
        brake = self.brake
        return brake["pad_speed"], brake["pad_friction_low"], brake["pad_friction_high"]

    def _valve_constants(self):
        """The solenoid model's figures as :class:`.coach_kernel.Constants` reads them."""
        v, volume = self.valves, self.cylinders.volume
        cd = v["discharge_coefficient"]
        return (valves.rate_factor(v["fill_area"], cd, volume),
                valves.rate_factor(v["vent_area"], cd, volume), v["switch_delay"],
                v["min_pulse"], v["band"])

    def _supply_constants(self):
        """The supply's figures as :class:`.coach_kernel.Constants` reads them."""
        demand, start, p_max = self._demand
        volume = self.supply["volume"]
        return (float(self.reservoir), self.cylinders.volume / volume, 1e3 * volume / P_ATM,
                supply.choke_factor(self.supply), self.supply["brake_pipe_pressure"],
                supply.brake_pipe_braking(self.supply, demand, p_max), start)

    def supply_figures(self) -> dict:
        """The supply per run: its least pressure over the stop [bar] (NaN without the
        reservoir) and whether it ran short."""
        return {"supply_min_bar": self.supply_min / BAR, "supply_short": self.supply_short_s > 0.0}

    @staticmethod
    def _field(grid: TribologyGrid):
        return (grid.segments, grid.fixed, grid.drawn_rows,
                float(grid.x0), float(grid.dx))

    def _cleaning(self):
        if self.cleaning is None:
            return (np.zeros((1, 4, 1)), 0.0, 1.0, 1.0, 0.0)
        c = self.cleaning
        return (c.energy, float(c.x0), float(c.cell), float(c.scale), float(c.max_cleaned))

    def _coupler_forces(self):
        """The coupler force [N] at the start of each substep of the coming period."""
        t_coupler, f_coupler = self.coupler
        if not t_coupler.size:
            return self._no_coupler
        forces = np.empty(self.substeps)
        t = self.t
        for i in range(self.substeps):
            forces[i] = np.interp(t, t_coupler, f_coupler)
            t += self.h
        return forces

    def _lag(self, dt):
        """The cylinders' first-order lag share over a substep of the period ``dt``."""
        if dt != self._lag_dt:
            self._lag_dt, self._lag_share = dt, self.cylinders.lag(dt / self.substeps)
        return self._lag_share

    def advance(self, command, p_h, dt):
        """Advance one control period ``dt`` with cylinder ``command`` (runs, 4) and ``p_h``
        (runs,) [Pa] (:func:`.coach_kernel.advance_period`).

        Runs that have come to a standstill stay frozen at their stopping state.
        """
        self.h = dt / self.substeps
        self.t = kernel.advance_period(
            *self._advance_args, self._coupler_forces(), contiguous(command, self.omega.shape),
            contiguous(p_h, self.x_body.shape), self.t, float(dt), self.substeps, self._lag(dt))

    def add_peak(self, obs: Observation) -> None:
        """Fill the adhesion peak into ``obs``, observed at this instant without it: ``obs`` then
        equals ``observe()`` (:func:`.coach_kernel.observe_peaks`)."""
        kernel.observe_peaks(*self._observe_args, *PEAK_SEARCH, obs.axle_x, obs.mu_peak,
                             obs.nu_peak)

    def observe(self, with_peak: bool = True) -> Observation:
        """The state at this instant; ``with_peak`` adds the local adhesion peak (costly; or
        :meth:`add_peak` later)."""
        n = self.x_body.size
        axles = np.empty((len(kernel.OBSERVED_AXLE_ROWS), n, 4))
        runs = np.empty((len(kernel.OBSERVED_RUN_ROWS), n))
        locked, stopped = np.empty((n, 4), bool), np.empty(n, bool)
        kernel.observe_axles(*self._observe_args, with_peak, *PEAK_SEARCH, axles, runs, locked,
                             stopped)
        omega, ang_acc, p_cyl, wheel_load, axle_x, creepage, mu_used, mu_peak, nu_peak = axles
        x, v, stop_time, stop_x = runs
        return Observation(
            t=self.t, x=x, v=v, omega=omega, creepage=creepage, ang_acc=ang_acc, p_cyl=p_cyl,
            axle_x=axle_x, wheel_load=wheel_load, mu_used=mu_used, mu_peak=mu_peak,
            nu_peak=nu_peak, locked=locked, stopped=stopped, stop_time=stop_time, stop_x=stop_x)
