#!/usr/bin/env python3
# profile-joint-fit.py — a 1-D prototype of what docs/REFINEMENT.md ("Edges along the pixel
# axes") names as the way left for clipped edges along a pixel axis: the frame's clipped edge
# profile measured from the frame itself, fitted together with the tags' geometry.
#
#   scripts/profile-joint-fit.py [EXPOSURE] [DRAWS]
#
# Four "tags" along a pixel row at the paper's spacing (692.05 px apart, 56.11 px modules,
# offsets and scales drawn at random), each with its outer edges (black inside) and the module
# boundaries of both polarities on its 9 grid lines (30 % of the inner ones left out, as a
# code leaves them), 2/sqrt(50) DN of noise (a row averaged along an edge). The image is
# formed by optics or by tp_render's pixel-grid blur (scripts/clipped-profile-fit.py), clipped
# at 255. Two estimates of each tag's offset and width (8 modules):
#   window sum + δ: each edge by tp_refine's window sum, then per tag the offset, scale and one
#     bloom δ that fit them (the pair correction, as the corner fit does it);
#   joint: the profile E (knots every 0.05 px, E(−u) for the other polarity, a small penalty on
#     its second differences) and every tag's offset and scale fitted to all the pixels at once
#     by damped Gauss–Newton, from the first estimate.
# Printed per draw: the worst offset and width error of each, px. Pure Python, ~2 s a draw.
import importlib.util
import math
import os
import random
import sys

_spec = importlib.util.spec_from_file_location(
    "cpf", os.path.join(os.path.dirname(os.path.abspath(__file__)), "clipped-profile-fit.py"))
cpf = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cpf)

C, SIGMA = cpf.C, cpf.SIGMA
HALF = 5                    # pixels either side of an edge
BIN = 0.05                  # knot spacing of the profile, px
UMAX = HALF + 1.0
NB = int(round(2 * UMAX / BIN)) + 1
SMOOTH = 0.01               # weight of the profile's second differences (DN² per DN²)
DAMP = 0.1
ITERATIONS = 20
NOISE = 2.0 / math.sqrt(50)


def make_tags(form, lo, hi, rng):
    tags = []
    for t in range(4):
        a = 1000.0 + 692.05 * t + rng.uniform(-0.5, 0.5)
        b = 56.11 * (1 + rng.uniform(-0.003, 0.003))
        obs = []
        for j in range(9):
            for pol in (-1, 1):             # +1: white towards +x
                if (j == 0 and pol == 1) or (j == 8 and pol == -1):
                    continue                # the outer edges have the black inside
                if 0 < j < 8 and rng.random() < 0.3:
                    continue
                x0 = a + b * j
                i0 = int(round(x0))
                for i in range(i0 - HALF, i0 + HALF + 1):
                    v = lo + (hi - lo) * form(pol * (i - x0), SIGMA) + rng.gauss(0, NOISE)
                    obs.append((j, pol, i, min(C, v)))
        tags.append({"a": a, "b": b, "obs": obs})
    return tags


def solve(A, y):
    n = len(y)
    M = [A[i][:] + [y[i]] for i in range(n)]
    for i in range(n):
        p = max(range(i, n), key=lambda r: abs(M[r][i]))
        M[i], M[p] = M[p], M[i]
        for r in range(i + 1, n):
            f = M[r][i] / M[i][i]
            if f != 0.0:
                row, ri = M[r], M[i]
                for c in range(i, n + 1):
                    row[c] -= f * ri[c]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        x[i] = (M[i][n] - sum(M[i][c] * x[c] for c in range(i + 1, n))) / M[i][i]
    return x


def knot(u):
    x = (u + UMAX) / BIN
    k = max(0, min(NB - 2, int(math.floor(x))))
    return k, x - k


def first_estimate(tags, lo):
    geo = []
    for t in tags:
        lines = {}
        for (j, pol, i, v) in t["obs"]:
            lines.setdefault((j, pol), []).append((i, v))
        rows, ys = [], []
        for (j, pol), pv in lines.items():
            pv.sort()
            vv = [v for _, v in pv]
            xw = cpf.window_sum(vv if pol == 1 else vv[::-1], lo)
            if xw is None:
                continue
            rows.append((1.0, j, -pol))     # the bloom δ moves an edge towards its black
            ys.append(pv[HALF][0] + (xw if pol == 1 else -xw))
        A = [[sum(r[p] * r[q] for r in rows) for q in range(3)] for p in range(3)]
        y = [sum(r[p] * v for r, v in zip(rows, ys)) for p in range(3)]
        sol = solve(A, y)
        geo += [sol[0], sol[1]]
    return geo


def joint(tags, geo, lo):
    o = 2 * len(tags)
    E, cnt = [0.0] * NB, [0.0] * NB
    for k, t in enumerate(tags):
        for (j, pol, i, v) in t["obs"]:
            q, f = knot(pol * (i - geo[2 * k] - geo[2 * k + 1] * j))
            E[q] += (1 - f) * v
            cnt[q] += 1 - f
            E[q + 1] += f * v
            cnt[q + 1] += f
    last = lo
    for q in range(NB):
        E[q] = E[q] / cnt[q] if cnt[q] > 0 else last
        last = E[q]
    theta = geo + E
    P = len(theta)
    for _ in range(ITERATIONS):
        N = [[0.0] * P for _ in range(P)]
        g = [0.0] * P
        for k, t in enumerate(tags):
            a, b = theta[2 * k], theta[2 * k + 1]
            for (j, pol, i, v) in t["obs"]:
                q, f = knot(pol * (i - a - b * j))
                e0, e1 = theta[o + q], theta[o + q + 1]
                slope = (e1 - e0) / BIN
                r = v - ((1 - f) * e0 + f * e1)
                J = {2 * k: -pol * slope, 2 * k + 1: -pol * j * slope, o + q: 1 - f, o + q + 1: f}
                for p1, j1 in J.items():
                    g[p1] += j1 * r
                    for p2, j2 in J.items():
                        N[p1][p2] += j1 * j2
        for q in range(1, NB - 1):
            d = theta[o + q - 1] - 2 * theta[o + q] + theta[o + q + 1]
            J = {o + q - 1: 1.0, o + q: -2.0, o + q + 1: 1.0}
            for p1, j1 in J.items():
                g[p1] -= SMOOTH * j1 * d
                for p2, j2 in J.items():
                    N[p1][p2] += SMOOTH * j1 * j2
        for q in range(P):
            N[q][q] *= 1.0 + DAMP
        theta = [x + s for x, s in zip(theta, solve(N, g))]
    return theta


def worst(tags, g):
    return (max(abs(g[2 * k] - t["a"]) for k, t in enumerate(tags)),
            max(abs(8 * (g[2 * k + 1] - t["b"])) for k, t in enumerate(tags)))


def main():
    exposure = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    draws = int(sys.argv[2]) if len(sys.argv) > 2 else 6
    lo, hi = 25.0 * exposure, 220.0 * exposure
    print("exposure x%g: worst tag offset / width error, px" % exposure)
    for name, form in (("optics", cpf.optics), ("renderer", cpf.renderer)):
        for seed in range(1, draws + 1):
            tags = make_tags(form, lo, hi, random.Random(seed))
            geo = first_estimate(tags, lo)
            theta = joint(tags, geo, lo)
            print("%-8s draw %d  window sum + δ %.4f / %.4f   joint %.4f / %.4f"
                  % ((name, seed) + worst(tags, geo) + worst(tags, theta)))


if __name__ == "__main__":
    main()
