#!/usr/bin/env python3
# clipped-profile-fit.py — would a model of the clipped edge profile locate an edge along a
# pixel axis without the phase error of the window sum? (docs/REFINEMENT.md, "Edges along the
# pixel axes")
#
#   scripts/clipped-profile-fit.py
#
# A black/white edge along a pixel column at phases 0, 0.05, ... 0.95 px, black 25 and white
# 220 DN times the exposure, clipped at 255. The image is formed by optics (a Gaussian of
# σ 0.8 px, then the pixel's area), by tp_render's pixel-grid blur, or by optics with a 5 %
# halo (a second Gaussian of 4σ). The edge is located by the window sum tp_refine_quad uses
# (±3 px) and by a least-squares fit of the optics model (that σ and white level) to the
# unclipped pixels, with the model exact or off by a little. Printed for each: the mean shift
# into the black and its peak-to-peak spread over the phases, px. The exact model has no
# spread; 5 % off in σ, 2 % in the hidden white, a 5 % halo or the renderer's blur leave
# 0.01–0.15 px. Pure Python, a few seconds.
import math

C = 255.0
SIGMA = 0.8
TAPS = range(-8, 9)


def Phi(x):
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def phi(x):
    return math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)


def optics(u, s):
    """White share of a pixel whose centre is u px on the white side: Gaussian, then area."""
    def psi(x):
        return x * Phi(x / s) + s * phi(x / s)
    return psi(u + 0.5) - psi(u - 0.5)


def renderer(u, s):
    """The pixel's area coverage, then a Gaussian sampled on the pixel grid (tp_render)."""
    g = [math.exp(-k * k / (2 * s * s)) for k in TAPS]
    total = sum(g)
    return sum(gk / total * min(max(u - k + 0.5, 0.0), 1.0) for gk, k in zip(g, TAPS))


def halo(u, s):
    return 0.95 * optics(u, s) + 0.05 * optics(u, 4 * s)


def pixels(form, lo, hi, x0, n=6):
    return [min(C, lo + (hi - lo) * form(i - x0, SIGMA)) for i in range(-n, n + 1)]


def window_sum(v, lo, n=3):
    """tp_refine's estimator: the window's sum against its mid-level, re-centred until it stays."""
    white = C if max(v) >= C - 0.5 else max(v)
    m, c, half = 0.5 * (lo + white), 0.0, (len(v) - 1) // 2

    def at(x):
        i0 = math.floor(x)
        f = x - i0
        return (1 - f) * v[i0 + half] + f * v[i0 + 1 + half]
    for _ in range(30):
        s = sum(at(c + k) for k in range(-n, n + 1)) - 0.5 * (at(c - n) + at(c + n))
        rise = at(c + n) - at(c - n)
        if rise <= 0:
            return None
        step = (2 * n * m - s) / rise
        c += step
        if abs(c) > n:
            return None          # walked off: the window holds too little of the step
        if abs(step) < 1e-10:
            return c
    return None


def model_fit(v, lo, sigma, hi, x, n=6):
    """x0 by Gauss–Newton on the unclipped pixels, the optics model with @sigma and @hi."""
    for _ in range(30):
        num = den = 0.0
        for i, vi in zip(range(-n, n + 1), v):
            if vi >= C - 0.5:
                continue
            m0 = min(C, lo + (hi - lo) * optics(i - x, sigma))
            d = (min(C, lo + (hi - lo) * optics(i - x - 1e-5, sigma)) - m0) / 1e-5
            num += d * (vi - m0)
            den += d * d
        if den == 0:
            break
        x += num / den
        if abs(num / den) < 1e-11:
            break
    return x


def spread(b):
    return sum(b) / len(b), max(b) - min(b)


def main():
    print("shift into the black (px): mean and peak-to-peak over the sub-pixel phase")
    for exposure in (2, 4, 8):
        lo, hi = 25.0 * exposure, 220.0 * exposure
        for name, form, sigma, white in (("optics, model exact", optics, SIGMA, hi),
                                         ("optics, model sigma +5 %", optics, 1.05 * SIGMA, hi),
                                         ("optics, model white +2 %", optics, SIGMA, 1.02 * hi),
                                         ("optics with a 5 % halo", halo, SIGMA, hi),
                                         ("renderer's pixel-grid blur", renderer, SIGMA, hi)):
            ws, fit = [], []
            for p in range(20):
                x0 = p / 20.0 - 0.5
                v = pixels(form, lo, hi, x0)
                xw = window_sum(v, lo)
                if xw is None:
                    break
                ws.append(x0 - xw)
                fit.append(x0 - model_fit(v, lo, sigma, white, xw))
            if len(ws) < 20:
                print("x%-2d %-27s the ±3 px window holds too little of the step" % (exposure, name))
                continue
            print("x%-2d %-27s window sum %+.4f / %.4f   model fit %+.5f / %.5f"
                  % (exposure, name, *spread(ws), *spread(fit)))


if __name__ == "__main__":
    main()
