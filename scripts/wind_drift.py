"""How far the horizontal wind model moves a drone off its line (docs/sim2real.md, "Lateral wind").

Flies N drones straight ahead at a constant speed through uav_sim's dynamics with Dryden turbulence of
intensity sigma (m/s; no mean wind, since the velocity loop already holds the mean at take-off) and
reports the std of the felt remainder the loop has not cancelled (m/s) and of the sideways offset
from the straight line after a few horizons (m). Writes one JSON.

    python scripts/wind_drift.py --sigma 0.6 1.5 --json docs/results/wind_drift.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from uav_sim.dynamics import DroneBatch, DynamicsConfig, WindInput, integrate
from uav_sim.perturb import Sim2RealConfig


def drift(sigma: float, n: int, speed: float, period: float, horizons: list[float], seed: int) -> dict:
    s2r = Sim2RealConfig()
    cfg = DynamicsConfig(speed_noise_std=0.0, yaw_rate_noise_std=0.0, gust_probability=0.0)
    rng = np.random.default_rng(seed)
    drones = DroneBatch.zeros(n)
    drones.turb[:] = sigma * rng.standard_normal((n, 2))  # stationary from the start, as at reset
    steps = round(max(horizons) / period)
    lateral, felt = [], []
    for _ in range(steps):
        wind = WindInput(np.zeros((n, 2)), np.full(n, sigma), rng.standard_normal((n, cfg.substeps, 2)),
                         s2r.wind_length_m, s2r.wind_rejection_tau)
        still = np.zeros((n, 4))  # no actuation noise, no vertical gusts
        integrate(drones, np.full(n, speed), np.zeros(n), still, np.ones(n, bool), period, cfg, wind)
        lateral.append(drones.pos[:, 1].copy())
        felt.append(drones.drift.copy())
    felt_std = float(np.asarray(felt)[int(1.0 / period):].std())  # after the first second
    offsets = {f"{h:g}": float(np.asarray(lateral)[round(h / period) - 1].std()) for h in horizons}
    return {"sigma_m_s": sigma, "felt_remainder_std_m_s": felt_std, "lateral_offset_std_m": offsets}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sigma", type=float, nargs="+", default=[0.6, 1.5], help="Dryden sigma_u (m/s)")
    ap.add_argument("--drones", type=int, default=2000)
    ap.add_argument("--speed", type=float, default=2.0, help="forward speed (m/s)")
    ap.add_argument("--horizons", type=float, nargs="+", default=[5.0, 10.0, 20.0], help="seconds")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    s2r = Sim2RealConfig()
    out = {"command": "python scripts/wind_drift.py " + " ".join(f"--sigma {s}" for s in a.sigma),
           "drones": a.drones, "speed_m_s": a.speed, "control_period_s": 0.25,
           "wind_length_m": s2r.wind_length_m, "wind_rejection_tau_s": s2r.wind_rejection_tau,
           "rows": [drift(s, a.drones, a.speed, 0.25, a.horizons, a.seed) for s in a.sigma]}
    text = json.dumps(out, indent=2)
    print(text)
    if a.json:
        a.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
