"""PROTOTYPE probe for issue 24 (hold): hold_attitude_path on the benchmark's pairs."""
import math, os, pickle, sys, time, warnings
import numpy as np
from smsrs_plan import load_chain
from smsrs_plan.planning.attitude.hold import hold_attitude_path
from smsrs_plan.planning.timing.along_path import plan_along_path


def main():
    rows = pickle.load(open(os.environ.get("PAIRS", "/tmp/hold/pairs9.pkl"), "rb"))
    chain = load_chain(os.environ.get("CHAIN", "smsrs9"))
    which = sys.argv[1].split(",")
    kw = {}
    for a in sys.argv[2:]:
        if "=" in a:
            k, v = a.split("=")
            kw[k] = eval(v)
    verbose = "-v" in sys.argv
    if verbose:
        import logging; logging.basicConfig(level=logging.DEBUG, format="%(message)s")
    res = []
    for r in rows:
        if r["label"] not in which and "all" not in which and not any(r["label"].startswith(w.rstrip("*")) for w in which if w.endswith("*")):
            continue
        out = hold_attitude_path(chain, r["q0"], r["q1"], waypoints_rad=None if r["direct"] else r["W"], **kw)
        tr = plan_along_path(out.candidate, chain, check=False)
        ratio = tr.duration_s / r["free_duration"]
        b = out.band
        bd = f"band {math.degrees(b.bound_rad):.3f} (sampled {math.degrees(b.sampled_max_rad):.3f}, {b.n_checks} checks)" if b is not None else "band -"
        print(f"{r['label']:16s} free {r['free_turn']:6.1f} {'OK ' if out.success else 'NO '} {bd} end {out.attitude_error_deg:.1e}/{out.attitude_error_independent_deg:.1e} dur x{ratio:.2f} t {out.timing_s['total']:5.2f} s (qp {out.timing_s['qp']:.2f}/{out.qp_calls}) it {out.iterations} {out.status}" + ("" if out.success else " | " + out.message), flush=True)
        res.append(dict(label=r["label"], ok=out.success, ratio=ratio, t=out.timing_s["total"]))
    if res:
        t = [x["t"] for x in res]; rr = [x["ratio"] for x in res]
        print(f"held {sum(x['ok'] for x in res)}/{len(res)}; time median {np.median(t):.2f} max {max(t):.2f}; ratio median {np.median(rr):.2f} max {max(rr):.2f}")


if __name__ == "__main__":
    warnings.simplefilter("ignore")
    main()
