#!/usr/bin/env python3
"""Are the relaxed reference's sorties flyable when passing within Rc? (issue #16)

Takes a relaxed sortie_reference.py solution (`--relax-radius`: every pair Rc shorter at each
checkpoint end, a yardstick, not a plan) and evaluates every route with flyable.py (touch points
within Rc, shortest safe SafeGrid legs, the plan.json time model). When a route does not fit,
it searches for a solution with the same number of sorties that does, for a bounded number of
rounds: PyVRP again on the relaxed matrix in which the pairs of the routes that failed are
raised to their flyable leg lengths (as sortie_reference.py makes used pairs exact; a pair's
value only grows), warm-started from the last solution, seed --seed, then every route evaluated
again. The answer is "flyable solution with K sorties found" (its routes and times) or "none
found in N rounds" with the closest round (its longest route's time over U). When the rounds
find none, rounds on partly relaxed models (`--alphas`: every pair alpha Rc shorter at each
checkpoint end, PyVRP with the same count from the relaxed solution) are evaluated the same
way; when they find none either, a flyable local search of its own (`Repair`: relocations and swaps out of the
longest route that does not fit, each evaluated with flyable.py) runs from the relaxed
solution and from the closest round (relocations, moves within a route and swaps around
the longest route, screened on the relaxed matrix, each kept one evaluated with flyable.py).

Nothing of terraplan's planner: its plan.json gives the problem's constants and home only.

Usage: search_flyable.py --plan PLAN.json --dem DEM --checkpoints CPS.csv --ref RELAXED.json
       [--cache grid-cache.npz] [--rounds 8] [--seed 1] [--json OUT.json] [--through REF.json]
`--through`: also evaluate the through-point reference's routes (its count) the same way.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import flyable as fl  # noqa: E402
import sortie_reference as sr  # noqa: E402


def summary(ev, u):
    longest = max(e["flyable_s"] for e in ev)
    return {"all_fit": all(e["fits"] for e in ev), "over": sum(not e["fits"] for e in ev),
            "longest_flyable_s": longest, "longest_over_u_s": round(longest - u, 1),
            "flyable_s": [e["flyable_s"] for e in ev]}


class Repair:
    """A flyable local search of our own after the PyVRP rounds. Candidate moves out of the
    longest route: a checkpoint moved into another route (at its two cheapest insertion points
    on the relaxed matrix) or elsewhere in its own route (three), or swapped with one of its 4
    nearest checkpoints in another route. Candidates are ranked by the relaxed matrix's change
    of each changed route's time, the best `screen` are evaluated with flyable.py, and the one
    that most cuts the total time over U is kept (the other route may go over if the total
    drops: an ejection chain); until every route fits or no move helps (at most `moves`)."""

    def __init__(self, flyer, c, full, screen=16):
        self.flyer, self.c, self.full, self.screen = flyer, c, full, screen
        self.memo = {}
        self.evaluations = 0

    def time(self, r):
        key = tuple(r)
        if key not in self.memo:
            if r:
                self.evaluations += 1
                res = self.flyer.route(list(r))
                self.memo[key] = (self.c["overhead_s"] + res["flyable_m"] / self.c["speed_m_s"]
                                  + self.c["hold_s"] * len(r))
            else:
                self.memo[key] = 0.0
        return self.memo[key]

    def rel(self, r):
        seq = [0] + list(r) + [0]
        return sum(self.full[seq[k], seq[k + 1]] for k in range(len(seq) - 1))

    def inserts(self, r, x, keep):
        seq = [0] + r + [0]
        f = self.full
        cost = [f[seq[i], x] + f[x, seq[i + 1]] - f[seq[i], seq[i + 1]] for i in range(len(seq) - 1)]
        return [r[:i] + [x] + r[i:] for i in np.argsort(cost)[:keep]]

    def run(self, routes, moves=30, log=None):
        u, v = self.c["usable_s"], self.c["speed_m_s"]
        routes = [list(r) for r in routes]
        times = [self.time(r) for r in routes]

        def over(ts):
            return sum(max(0.0, t - u) for t in ts)

        for _ in range(moves):
            now = over(times)
            if now <= 0:
                break
            i = int(np.argmax(times))
            cands = []  # (new routes {index: route}, what)
            where = {y: j for j, r in enumerate(routes) if j != i for y in r}
            for xi, x in enumerate(routes[i]):
                ri = routes[i][:xi] + routes[i][xi + 1:]
                for j in range(len(routes)):
                    if j != i:
                        for rj in self.inserts(routes[j], x, 2):
                            cands.append(({i: ri, j: rj}, f"move {x - 1} to route {j + 1}"))
                for r2 in self.inserts(ri, x, 3):
                    if r2 != routes[i]:
                        cands.append(({i: r2}, f"move {x - 1} within route {i + 1}"))
                for y in sorted(where, key=lambda y: self.full[x, y])[:4]:
                    j = where[y]
                    yj = routes[j].index(y)
                    cands.append(({i: routes[i][:xi] + [y] + routes[i][xi + 1:],
                                   j: routes[j][:yj] + [x] + routes[j][yj + 1:]},
                                  f"swap {x - 1} with {y - 1} of route {j + 1}"))

            def estimate(ch):
                ts = list(times)
                for k, r in ch.items():
                    ts[k] = times[k] + (self.rel(r) - self.rel(routes[k])) / v
                return over(ts), sum(ts)

            cands.sort(key=lambda cw: estimate(cw[0]))
            best = None
            for ch, what in cands[: self.screen]:
                ts = list(times)
                for k, r in ch.items():
                    ts[k] = self.time(r)
                score = (over(ts), sum(ts))
                if best is None or score < best[0]:
                    best = (score, ch, what)
            if best is None or best[0][0] >= now - 1e-6:
                break
            for k, r in best[1].items():
                routes[k] = r
                times[k] = self.time(r)
            if log is not None:
                log.append({"move": best[2], "over_s": round(over(times), 1),
                            "longest_s": round(max(times), 1)})
            print(f"  repair: {best[2]}; total over U {over(times):.1f} s, longest "
                  f"{max(times) / 60:.2f} min ({self.evaluations} routes evaluated)", flush=True)
        return [r for r in routes if r]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plan", required=True)
    ap.add_argument("--dem", required=True)
    ap.add_argument("--checkpoints", required=True)
    ap.add_argument("--ref", required=True, help="a relaxed sortie_reference.py JSON")
    ap.add_argument("--through", help="the through-point sortie_reference.py JSON (also evaluated)")
    ap.add_argument("--cache")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--iterations", type=int, default=20000)
    ap.add_argument("--time-limit", type=float, default=120.0)
    ap.add_argument("--alphas", default="0.9,0.8,0.75,0.7,0.65,0.6,0.5",
                    help="then rounds on a partly relaxed model (alpha Rc off each checkpoint end)")
    ap.add_argument("--screen", type=int, default=24,
                    help="local search: candidate moves evaluated with flyable.py per move")
    ap.add_argument("--json")
    a = ap.parse_args()
    t0 = time.time()
    plan, c, dist, nodes = fl.load_problem(a.plan, a.dem, a.checkpoints, a.cache)
    ref = json.load(open(a.ref))
    if not ref.get("relaxed_radius_m"):
        raise SystemExit(f"{a.ref}: not a relaxed reference (relaxed_radius_m is 0)")
    limit = dist.g.limit
    flyer = fl.Flyer(dist.g, nodes, c["radius"])
    u = c["usable_s"]
    out = {"ref": os.path.abspath(a.ref), "usable_s": u, "radius_m": c["radius"],
           "sorties": ref["sorties"], "seed": a.seed, "iterations": a.iterations,
           "alphas": a.alphas, "screen": a.screen}
    if a.through:
        th = json.load(open(a.through))
        ev = fl.evaluate(flyer, [[k + 1 for k in r] for r in th["routes"]], c, limit)
        out["through_reference"] = {"sorties": len(ev), "ref_route_s": th["route_s"],
                                    **summary(ev, u), "routes": ev}
        print(f"through-point reference, {len(ev)} sorties: flyable longest "
              f"{out['through_reference']['longest_flyable_s'] / 60:.1f} of {u / 60:.1f} min",
              flush=True)

    # The relaxed matrix, with the failed routes' pairs raised to their flyable leg lengths.
    dist.relax = c["radius"]
    raised = {}
    base_matrix = dist.matrix

    def matrix():
        full, known = base_matrix()
        for (p, q), v in raised.items():
            full[p, q] = full[q, p] = max(full[p, q], v)
        return full, known

    dist.matrix = matrix
    routes = [[k + 1 for k in r] for r in ref["routes"]]
    k = len(routes)
    rounds, found, closest = [], None, None

    def record(info, label, routes):
        """Evaluate `routes` with flyable.py into the round `info` (appended to `rounds`),
        print its line, and keep it as `closest` when its longest route is the shortest yet."""
        nonlocal closest
        ev = fl.evaluate(flyer, routes, c, limit)
        s = summary(ev, u)
        info.update(s)
        info["routes"] = ev
        rounds.append(info)
        print(f"{label}: {s['over']} of {len(ev)} routes over; longest flyable "
              f"{s['longest_flyable_s'] / 60:.2f} of {u / 60:.1f} min ({s['longest_over_u_s']:+.1f} s)",
              flush=True)
        if closest is None or s["longest_flyable_s"] < closest["longest_flyable_s"]:
            closest = {"round": info["round"], **s}
        return ev, s

    for rnd in range(a.rounds + 1):
        info = {"round": rnd}
        if rnd > 0:
            ts = time.time()
            new, feas, it, secs, hit = sr.solve(dist, c, k, a.seed, a.iterations, a.time_limit, routes)
            full, _ = dist.matrix()
            model_s = [sr.route_cost(r, full, c)[0] for r in new]
            info.update({"solve": {"feasible": feas, "routes": len(new), "iterations": it,
                                   "seconds": round(secs, 1), "time_limit_hit": hit,
                                   "model_longest_s": round(max(model_s), 1)},
                         "pairs_raised": len(raised)})
            if not feas or len(new) > k:
                info["stop"] = "PyVRP found no feasible solution with the raised pairs"
                rounds.append(info)
                print(f"round {rnd}: PyVRP infeasible with {len(raised)} pairs raised "
                      f"({time.time() - ts:.0f} s)", flush=True)
                break
            routes = new
        ev, s = record(info, f"round {rnd}", routes)
        if s["all_fit"]:
            found = rnd
            break
        for e, r in zip(ev, routes):
            if e["fits"]:
                continue
            seq = [0] + r + [0]
            for (p, q), leg in zip(zip(seq[:-1], seq[1:]), e["leg_m"]):
                key = (min(p, q), max(p, q))
                raised[key] = max(raised.get(key, 0.0), leg)
    # Rounds on a partly relaxed model: every pair alpha Rc shorter at each checkpoint end
    # (alpha = 1 is the relaxed model, 0 the through-point one), K vehicles, warm-started from
    # the relaxed solution; each solution evaluated with flyable.py.
    dist.matrix = base_matrix
    for alpha in ([float(x) for x in a.alphas.split(",")] if a.alphas and found is None else []):
        dist.relax = alpha * c["radius"]
        info = {"round": f"alpha {alpha:g}"}
        new, feas, it, secs, hit = sr.solve(dist, c, k, a.seed, a.iterations, a.time_limit,
                                            [[k2 + 1 for k2 in e["checkpoints"]] for e in rounds[0]["routes"]])
        info["solve"] = {"feasible": feas, "routes": len(new), "iterations": it,
                         "seconds": round(secs, 1), "time_limit_hit": hit}
        if not feas or len(new) > k:
            info["stop"] = f"PyVRP found no feasible solution with {k} vehicles at alpha {alpha:g}"
            rounds.append(info)
            print(f"alpha {alpha:g}: PyVRP infeasible with {k} vehicles", flush=True)
            break
        _, s = record(info, f"alpha {alpha:g}", new)
        if s["all_fit"]:
            found = info["round"]
            break
    dist.relax = c["radius"]
    if found is None:
        # The flyable local search, from the relaxed reference's own solution and from the
        # closest round's.
        dist.matrix = base_matrix
        rep = Repair(flyer, c, base_matrix()[0], a.screen)
        by_name = {str(r["round"]): r for r in rounds if "routes" in r}
        # From the relaxed solution, the round with the shortest longest route, and the round
        # with the least total time over U.
        least = min(by_name.values(), key=lambda r: sum(max(0.0, t - u) for t in r["flyable_s"]))
        starts = []
        for st in ("0", str(closest["round"]), str(least["round"])):
            if st not in starts:
                starts.append(st)
        for st in starts:
            start = [[k2 + 1 for k2 in e["checkpoints"]] for e in by_name[st]["routes"]]
            log = []
            print(f"repair from round {st}:", flush=True)
            fixed = rep.run(start, log=log)
            ev = fl.evaluate(flyer, fixed, c, limit)
            s = summary(ev, u)
            rounds.append({"round": f"repair from round {st}", "moves": log, **s, "routes": ev})
            print(f"repair from round {st}: {s['over']} of {len(ev)} routes over; longest "
                  f"{s['longest_flyable_s'] / 60:.2f} min ({s['longest_over_u_s']:+.1f} s)", flush=True)
            if s["longest_flyable_s"] < closest["longest_flyable_s"]:
                closest = {"round": f"repair from round {st}", **s}
            if s["all_fit"] and len(ev) <= k:
                found = f"repair from round {st}"
                break
    if found is not None:
        out["answer"] = f"flyable solution with {k} sorties found ({found})"
    else:
        out["answer"] = (f"none found ({len(rounds)} rounds incl. repairs); closest: {closest['round']}, "
                         f"longest route {closest['longest_over_u_s']:+.1f} s over U")
    out.update({"found_round": found, "closest": closest, "rounds": rounds,
                "searches": flyer.searches, "seconds": round(time.time() - t0, 1),
                "versions": sr.versions()})
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    print(out["answer"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
