"""How well the set-up procedures recover the twin's known truth from noisy touches and wrenches:
each procedure run on `SimRigArm` (both arms, many seeds) and its error against the sim's own
tool, port and payload. The figures quoted in docs/rig.md come from

    python -m roboscope_gym.rig.accuracy --seeds 50

The chain is the user's: the TCP calibrated by `calibrate_tcp`, the port registered with that
calibrated TCP, the payload estimated with it. Refused runs are counted, and their errors kept.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.rig.procedures import (
    Refused,
    SimGuide,
    SimNoise,
    SimRigArm,
    calibrate_tcp,
    estimate_payload,
    register_port,
)

#: the sim's tool in the study: a little off the nominal, as a real forceps' mount is
TRUE_TCP = (0.0005, -0.0003, 0.2978)


def _quiet(_text: str) -> None:
    pass


def study(seeds: int = 20, touches=(4, 5, 6), port_touches: int = 3, orientations: int = 6,
          noise: SimNoise | None = None) -> dict:
    """Errors per procedure over `seeds` runs per arm: {"tcp": {n: {...}}, "port": {...},
    "payload": {...}}; each entry has the errors' median, 95th percentile and max, and the
    number of refusals."""
    noise = noise or SimNoise()
    out: dict = {"tcp": {}, "port": {}, "payload": {}}
    truth = np.array(TRUE_TCP)
    for n in touches:
        err, cond, resid, refused = [], [], [], 0
        port_err: list[float] = []
        port_err_true: list[float] = []
        port_refused = [0, 0]
        for k, arm in enumerate(ARM_NAMES):
            for seed in range(seeds):
                a = SimRigArm(arm, DEFAULT, true_tcp=TRUE_TCP, noise=noise, seed=100_000 * k + 1000 * n + seed)
                g = SimGuide(a.operator, echo=_quiet)
                try:
                    r = calibrate_tcp(a, g, n=n)
                except Refused as e:
                    refused += 1
                    r = e.result
                err.append(np.linalg.norm(r.tcp - truth))
                cond.append(r.condition)
                resid.append(r.max)
                if n == touches[0]:
                    m = DEFAULT.mount(arm)
                    for j, (tcp, errs) in enumerate(((r.tcp, port_err), (truth, port_err_true))):
                        try:
                            p = register_port(a, g, tcp, m.base_pos, m.base_yaw, n=port_touches)
                        except Refused as e:
                            port_refused[j] += 1
                            p = e.result
                        errs.append(float(np.linalg.norm(p.point - DEFAULT.box.port_position(m.port))))
        out["tcp"][n] = dict(_stats(err), refused=refused, runs=len(err), condition_min=min(cond),
                             residual_max=max(resid))
        if port_err:
            out["port"] = dict(_stats(port_err), runs=len(port_err), touches=port_touches, tcp_touches=n,
                               true_tcp=_stats(port_err_true), refused=port_refused[0],
                               refused_true_tcp=port_refused[1])
    mass, cog, refused = [], [], 0
    for k, arm in enumerate(ARM_NAMES):
        for seed in range(seeds):
            a = SimRigArm(arm, DEFAULT, true_tcp=TRUE_TCP, noise=noise, seed=100_000 * k + seed)
            try:
                pay = estimate_payload(a, SimGuide(a.operator, echo=_quiet), TRUE_TCP, n=orientations)
            except Refused as e:
                refused += 1
                pay = e.result
            mass.append(abs(pay.mass / a.true_mass - 1.0))
            cog.append(np.linalg.norm(pay.cog - a.true_cog))
    out["payload"] = dict(mass=_stats(mass), cog=_stats(cog), refused=refused, runs=len(mass),
                          orientations=orientations)
    return out


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    return dict(median=float(np.median(x)), p95=float(np.percentile(x, 95)), max=float(x.max()))


def report(s: dict) -> str:
    lines = ["TCP (4-point method), |tcp - true| over both arms:"]
    for n, r in s["tcp"].items():
        lines.append(f"  {n} touches: median {1e3 * r['median']:.3f} mm, 95 % {1e3 * r['p95']:.3f} mm, max "
                     f"{1e3 * r['max']:.3f} mm "
                     f"({r['refused']} of {r['runs']} refused; conditioning >= {math.degrees(r['condition_min']):.1f} "
                     f"deg, residual max <= {1e3 * r['residual_max']:.3f} mm)")
    p = s["port"]
    lines.append(f"port pivot ({p['touches']} touches, the TCP from {p['tcp_touches']} touches), |pivot - true|: "
                 f"median {1e3 * p['median']:.3f} mm, 95 % {1e3 * p['p95']:.3f} mm, max {1e3 * p['max']:.3f} mm "
                 f"({p['refused']} of {p['runs']} refused); with the sim's true TCP: median "
                 f"{1e3 * p['true_tcp']['median']:.3f} mm, 95 % {1e3 * p['true_tcp']['p95']:.3f} mm, max "
                 f"{1e3 * p['true_tcp']['max']:.3f} mm ({p['refused_true_tcp']} refused)")
    q = s["payload"]
    lines.append(f"payload ({q['orientations']} orientations): mass error median {100 * q['mass']['median']:.2f} %, 95 "
                 f"% {100 * q['mass']['p95']:.2f} %, max {100 * q['mass']['max']:.2f} %; cog error median "
                 f"{1e3 * q['cog']['median']:.2f} mm, 95 % {1e3 * q['cog']['p95']:.2f} mm, max "
                 f"{1e3 * q['cog']['max']:.2f} mm "
                 f"({q['refused']} of {q['runs']} refused)")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="runs per arm and setting")
    ap.add_argument("--touch-noise-mm", type=float, default=0.2, help="each touch's error, mm per axis")
    ap.add_argument("--orientations", type=int, default=6, help="the payload estimate's wrist orientations")
    args = ap.parse_args(argv)
    print(report(study(args.seeds, orientations=args.orientations, noise=SimNoise(touch=args.touch_noise_mm / 1e3))))


if __name__ == "__main__":
    main()
