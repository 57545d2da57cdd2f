"""A room heated by an on/off boiler (3 to 6 kW when on), with a vent above 23 degC.

The problem of docs/tutorial.md as a problem file for ``hmpc``:

    T+ = T + Ts / C * (power + gain - UA (T - T_out) - vent(T))      (degC, Ts = 0.25 h)
    power = on * (P_min + (P_max - P_min) u),  vent(T) = 0.6 max(T - 23, 0)   (kW)

with the forecast of the tutorial (outdoor temperature, solar gains, a set point of
17 degC before 7:00 and 21 degC after) starting at 6:00, and a "real" room with 20 % more
thermal capacity than the model as the plant of ``hmpc simulate``.

    hmpc solve docs/examples/room_heating.py --horizon 6 --t0 17 --json
"""

from __future__ import annotations

import numpy as np

from toolbox.hybrid import Cost, HybridSystem, Implies, Not, PWARegion
from toolbox.problem_file import Option, Problem

OPTIONS = {
    "horizon": Option(6, int, "prediction horizon N (steps of 0.25 h)"),
    "t0": Option(17.0, float, "room temperature at 6:00, degC"),
    "steps": Option(40, int, "closed-loop steps for simulate (0.25 h each)"),
}

Ts = 0.25                   # sample time, h
C = 2.0                     # thermal capacity of the room (model), kWh/K
C_REAL = 2.4                # ... and of the real room, kWh/K
UA = 0.15                   # loss through the envelope, kW/K
P_MIN, P_MAX = 3.0, 6.0     # boiler power when on, kW
T_VENT, K_VENT = 23.0, 0.6  # vent threshold, degC, and its loss, kW/K
PRICE = 0.30                # energy price, EUR/kWh


def system() -> HybridSystem:
    """The hybrid declaration (state T, inputs u and on, parameters T_out, gain, T_ref)."""
    room = HybridSystem("room_heating")
    T = room.state("T", 1, lb=5.0, ub=35.0)
    u = room.input("u", 1, lb=0.0, ub=1.0)
    on = room.binary("on")
    T_out = room.parameter("T_out")
    gain = room.parameter("gain")
    room.parameter("T_ref")
    power = room.product(on, P_MIN + (P_MAX - P_MIN) * u, name="power")
    vent = room.pwa([PWARegion(H=[[1.0]], h=[T_VENT], A=[[0.0]], f=[0.0]),
                     PWARegion(H=[[-1.0]], h=[-T_VENT], A=[[K_VENT]], f=[-K_VENT * T_VENT])],
                    T, name="vent")
    room.set_dynamics(T, T + Ts / C * (power + gain - UA * (T - T_out) - vent))
    room.add_logic(Implies(room.variables["vent_d1"].sym, Not(on)),
                   name="no_heating_while_venting")
    return room


def cost(room: HybridSystem) -> Cost:
    """Comfort, energy bill (EUR) and boiler cycling."""
    T, on = room.variables["T"].sym, room.variables["on"].sym
    power, T_ref = room.variables["power"].sym, room.variables["T_ref"].sym
    return (Cost().track(T, 1.0, ref=T_ref, terminal_weight=1.0)
            .linear(power, PRICE * Ts).switch_penalty(on, 0.1))


def forecast(steps: int, horizon: int) -> dict[str, np.ndarray]:
    """Outdoor temperature (degC), gains (kW) and set point (degC) from 6:00, per step."""
    hours = 6.0 + Ts * np.arange(steps + horizon + 1)
    return {"T_out": 8.0 + 4.0 * np.sin((hours - 9.0) * np.pi / 12.0),
            "gain": np.where((hours >= 11.0) & (hours < 15.0), 3.0, 0.0),
            "T_ref": np.where(hours >= 7.0, 21.0, 17.0)}


def build(horizon: int = 6, t0: float = 17.0, steps: int = 40) -> Problem:
    """The problem with its options."""
    room = system()
    data = forecast(steps, horizon)

    def params(k: int) -> dict[str, np.ndarray]:
        return {name: values[k:k + horizon + 1] for name, values in data.items()}

    def real_room(x: np.ndarray, applied: np.ndarray, k: int) -> np.ndarray:
        u_k, on_k = applied
        p = on_k * (P_MIN + (P_MAX - P_MIN) * u_k)
        v = K_VENT * max(x[0] - T_VENT, 0.0)
        return x + Ts / C_REAL * (p + data["gain"][k] - UA * (x[0] - data["T_out"][k]) - v)

    return Problem(room, cost(room), int(horizon), np.array([float(t0)]), params, int(steps),
                   plant=real_room, name="room_heating")
