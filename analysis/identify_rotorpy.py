"""Identifies RotorPy's Hummingbird from an excitation flight (issue 21, item 3).

Flies ``identification.excitation_commands`` (15 s multi-sine, peak 2 m/s^2) on
``RotorPyVehicle`` from hover in calm air, through the mission's command path (the
project's player at dt = 1/40 s; SE3Control at 1/320 s), writes the flight log CSV,
runs ``identify_command`` on it and writes the scenario tables to
``analysis/results/rotorpy_model.toml``. The report
(``analysis/results/rotorpy_identification.md``) compares the fit with the values
RotorPy's parameter file implies (``parameter_file_values``):

- drag: RotorPy's rotor drag on the airspeed, summed over the rotors at hover,
  ``c = n k_d omega_hover / m`` (its quadratic body drag ``c_D |v| / m`` is reported,
  not modelled);
- lag: SE3Control's attitude law ``omega' = -kp_att e - kd_att omega`` acts through
  first-order motors (tau_m), a zero-order hold at the controller period h and one
  period of command latency, with RotorPy's rotor-drag damping of the body rates
  ``beta = n k_z omega_hover r^2 / I``. That linear vehicle is third order, not in the
  model's family ``omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2) e^{-s tau}``; its
  "true" family parameters are the family's best fit to the linear vehicle's exact
  response to the same commands (``linear_vehicle_velocities``, no RotorPy code
  involved). Also shown: the naive reading (sqrt(kp_att), kd_att / (2 sqrt(kp_att)),
  tau_m) and the mean delay ``(kd_att + beta) / kp_att + h``, which the family
  reproduces as ``2 zeta / omega_n + tau``.

Run: ``python analysis/identify_rotorpy.py`` (needs the rotorpy extra; a few minutes).
"""

from __future__ import annotations

import pathlib
import time

import numpy as np

from drake_reach.identification import (FlightLog, excitation_commands, identify,
                                        identify_command, write_flight_log)
from drake_reach.linear_model import expm

# analysis/_report.py: `python analysis/<script>.py` puts analysis/ on sys.path.
from _report import write_report

DT = 1.0 / 40.0
DURATION = 15.0
PEAK = 2.0             # m/s^2: the flight reaches 1.07 m/s, past the fastest mission (crossing, 1 m/s)
RESULTS = pathlib.Path(__file__).resolve().parent / "results"
GRAVITY = 9.81


def parameter_file_values(parameters: dict, control_period: float) -> dict:
    """What RotorPy's ``quad_params`` (and SE3Control's use of them) imply for the model."""
    count, mass = parameters["num_rotors"], parameters["mass"]
    hover = float(np.sqrt(mass * GRAVITY / (count * parameters["k_eta"])))
    arms = np.array(list(parameters["rotor_pos"].values()))
    kp, kd = float(parameters["kp_att"]), float(parameters["kd_att"])
    # Rotor drag on the z airspeed a body rate gives each hub: a moment -k_z omega r^2 p.
    beta = np.array([count * parameters["k_z"] * hover * np.mean(arms[:, 1]**2)
                     / parameters["Iyy"],     # pitch moves x
                     count * parameters["k_z"] * hover * np.mean(arms[:, 0]**2)
                     / parameters["Ixx"]])    # roll moves y
    return {
        "mass": mass, "hover_rotor_speed": hover,
        "drag": count * parameters["k_d"] * hover / mass,
        "body_drag_quadratic": np.array([parameters["c_Dx"], parameters["c_Dy"]]) / mass,
        "motor_time_constant": parameters["tau_m"], "kp_att": kp, "kd_att": kd,
        "rate_damping": beta, "control_period": control_period,
        "naive_frequency": np.sqrt(kp), "naive_damping": kd / (2.0 * np.sqrt(kp)),
        "mean_delay": (kd + beta) / kp + control_period,
    }


def linear_vehicle_velocities(commands, dt: float, values: dict) -> np.ndarray:
    """v_xy at k dt of the linearized RotorPy vehicle (``parameter_file_values``).

    Per axis: tilt theta (a = g theta), body rate q, motor-delivered angular
    acceleration m: ``theta' = q, q' = m - beta q, m' = (m_c - m) / tau_m,
    v' = g theta - c v``, with ``m_c = kp (u / g - theta) - kd q`` computed at every
    controller tick from the command the tick sees (the one in force just before it:
    the player latches on the same tick) and held over the period."""
    h, tau, c = values["control_period"], values["motor_time_constant"], values["drag"]
    kp, kd = values["kp_att"], values["kd_att"]
    ticks_per_step = int(round(dt / h))
    velocities = np.zeros((len(commands) + 1, 2))
    for axis in range(2):
        flow = np.zeros((5, 5))
        flow[0, 1], flow[1, 2], flow[1, 1] = 1.0, 1.0, -values["rate_damping"][axis]
        flow[2, 2], flow[2, 4] = -1.0 / tau, 1.0 / tau
        flow[3, 0], flow[3, 3] = GRAVITY, -c
        step = expm(flow * h)
        state = np.zeros(4)
        for tick in range(len(commands) * ticks_per_step):
            seen_step = -(-tick // ticks_per_step) - 1   # ceil(tick / ticks) - 1
            seen = commands[seen_step, axis] if seen_step >= 0 else 0.0
            if tick % ticks_per_step == 0 and tick > 0:
                velocities[tick // ticks_per_step, axis] = state[3]
            command = kp * (seen / GRAVITY - state[0]) - kd * state[1]
            state = step[:4, :4] @ state + step[:4, 4] * command
        velocities[-1, axis] = state[3]
    return velocities


def true_lag(commands, dt: float, values: dict):
    """The model family's best fit to the linear vehicle (no RotorPy code involved)."""
    return identify(FlightLog(dt=dt, commands=commands,
                              velocities=linear_vehicle_velocities(commands, dt, values)))


def main():
    from rotorpy.vehicles.hummingbird_params import quad_params

    from drake_reach.rotorpy_vehicle import DEFAULT_CONTROL_PERIOD, fly_commands

    commands = excitation_commands(DURATION, DT, peak=PEAK)
    load = _load()
    start = time.perf_counter()
    times, states = fly_commands(commands, DT, accuracy=1e-4)
    wall = time.perf_counter() - start
    log_path = RESULTS / "rotorpy_excitation.csv"
    write_flight_log(log_path, times, commands, states[:, 6:8], positions=states[:, 0:2])
    model = identify_command(log_path, RESULTS / "rotorpy_model.toml")
    values = parameter_file_values(quad_params, DEFAULT_CONTROL_PERIOD)
    truth = true_lag(commands, DT, values)
    lines = _report(values, truth, model, states, wall, load)
    write_report(RESULTS / "rotorpy_identification.md", lines)


def _load() -> float:
    with open("/proc/loadavg") as stream:
        return float(stream.read().split()[0])


def _error(value, reference) -> str:
    return f"{100.0 * (value - reference) / reference:+.1f}%"


def _report(values, truth, model, states, wall, load) -> list[str]:
    drag = values["drag"]
    fitted_delay = 2 * model.lag_damping / model.attitude_frequency + model.lag_delay
    rows = [
        ("drag c_x, 1/s", f"{drag:.4f}", f"{drag:.4f}", f"{model.velocity_drag[0]:.4f}",
         _error(model.velocity_drag[0], drag)),
        ("drag c_y, 1/s", f"{drag:.4f}", f"{drag:.4f}", f"{model.velocity_drag[1]:.4f}",
         _error(model.velocity_drag[1], drag)),
        ("omega_n, rad/s", f"{values['naive_frequency']:.2f}",
         f"{truth.attitude_frequency:.2f}", f"{model.attitude_frequency:.2f}",
         _error(model.attitude_frequency, truth.attitude_frequency)),
        ("zeta", f"{values['naive_damping']:.3f}", f"{truth.lag_damping:.3f}",
         f"{model.lag_damping:.3f}", _error(model.lag_damping, truth.lag_damping)),
        ("tau, ms", f"{1e3 * values['motor_time_constant']:.2f}",
         f"{1e3 * truth.lag_delay:.2f}", f"{1e3 * model.lag_delay:.2f}",
         _error(model.lag_delay, truth.lag_delay)),
        ("mean delay 2 zeta/omega_n + tau, ms", "",
         f"{1e3 * np.mean(values['mean_delay']):.2f} (closed form)",
         f"{1e3 * fitted_delay:.2f}", _error(fitted_delay, np.mean(values["mean_delay"]))),
    ]
    return [
        "# RotorPy Hummingbird: identified model against its parameter file",
        "",
        f"Excitation: {DURATION:g} s multi-sine, peak {PEAK:g} m/s^2, dt = {DT:g} s, "
        "calm air, from hover; flown on RotorPyVehicle (RotorPy 3 Multirotor + "
        "SE3Control at 1/320 s), RK3 at accuracy 1e-4. Generated by "
        "`analysis/identify_rotorpy.py`.",
        "",
        "| quantity | parameter file (naive) | parameter file (linear vehicle, fitted) "
        "| identified | error vs linear vehicle |",
        "|---|---|---|---|---|",
        *[f"| {' | '.join(row)} |" for row in rows],
        "",
        f"Linear vehicle's own fit residual: {truth.residual_max:.2e} m/s^2 (the family's "
        "mismatch to a third-order loop); RotorPy fit residual: max "
        f"{model.residual_max:.4f}, rms {model.residual_rms:.4f} m/s^2; input radius "
        f"written: {model.input_radius:.4f} m/s^2 (margin {model.margin:g}).",
        "",
        f"Parameter file: mass {values['mass']} kg, hover rotor speed "
        f"{values['hover_rotor_speed']:.1f} rad/s, kp_att {values['kp_att']:g}, kd_att "
        f"{values['kd_att']:g}, tau_m {1e3 * values['motor_time_constant']:g} ms, rotor-drag "
        f"rate damping beta {values['rate_damping'][0]:.3f} / {values['rate_damping'][1]:.3f}"
        f" 1/s, quadratic body drag c_D/m {values['body_drag_quadratic'][0]:.3f} 1/m.",
        "",
        f"Flight: largest excursion {np.max(np.abs(states[:, 0:2])):.2f} m, speed "
        f"{np.max(np.linalg.norm(states[:, 6:8], axis=1)):.2f} m/s, tilt "
        f"{np.max(np.abs(states[:, 3:5])):.3f} rad, altitude error "
        f"{np.max(np.abs(states[:, 2] - 1.0)) * 1e3:.2f} mm.",
        f"Wall time: {wall:.1f} s for {DURATION:g} simulated s ("
        f"{wall / DURATION:.2f} s per simulated s; load average {load:.1f} on 2 cores).",
    ]


if __name__ == "__main__":
    main()
