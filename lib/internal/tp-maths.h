/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-maths.h — the numerical kernels the libraries share (internal: linked into each shared
 * library as hidden symbols, never installed, never exported).
 *
 * One implementation of each: symmetric eigen-decomposition, best-fit rotation (Horn), the
 * homography of a quad and its centre, median and selection, convexity of a quad, finiteness
 * of a pose. Matrices are row-major doubles, M[3*row + col]; all arrays are the caller's
 * (borrowed for the call, nothing is kept or allocated unless said). No GError: the callers
 * word their own messages.
 */
#pragma once

#include <glib.h>
#include <tagpose/tp-pose.h>

G_BEGIN_DECLS

/* ---- eigen-decomposition ---------------------------------------------------------------- */

/* Eigen-decomposition of the symmetric n×n matrix @A (row-major, any n >= 1) by cyclic
 * Jacobi. @A is destroyed (left nearly diagonal). @evals (n) receives the eigenvalues in
 * ascending order; column j of @evecs (n×n, row-major: evecs[n*k + j]) the unit eigenvector
 * of evals[j], the columns forming an orthogonal matrix (also for repeated eigenvalues). Only
 * the symmetric part of @A matters to the result up to rounding. Unitless. */
G_GNUC_INTERNAL void tp_maths_sym_eigen (double *A, int n, double *evals, double *evecs);

/* ---- rotations ---------------------------------------------------------------------------- */

/* The rotation matrix of the quaternion @q = (w, x, y, z), normalised first; the identity for
 * q = 0. */
G_GNUC_INTERNAL void tp_maths_quat_to_rot (const double q[4], double R[9]);

/* Horn (1987): the proper rotation R maximising tr(Rᵀ·M) for a 3×3 correlation matrix
 * M = Σ b_i·a_iᵀ (M[3r + c] = Σ b_i[r]·a_i[c]), which is the R maximising Σ b_i·(R·a_i) for
 * centred point sets a → b, and the rotation nearest to M in the Frobenius norm. From the top
 * eigenvector of Horn's symmetric 4×4 quaternion matrix: always det R = +1, also for
 * coplanar points and det M <= 0. @R may alias @M. Unitless. */
G_GNUC_INTERNAL void tp_maths_rotation_from_correlation (const double M[9], double R[9]);

/* The rotation R maximising Σ b_i·(R·a_i) for @n point pairs @a -> @b (n×3 each), taken as
 * they are: the caller centres them (tp_maths_rigid_fit does). Any length unit. */
G_GNUC_INTERNAL void tp_maths_best_rotation (const double *a, const double *b, int n,
    double R[9]);

/* Least-squares rigid fit without scale of @n >= 1 points @src onto @dst (n×3 each, one
 * length unit): dst_i ≈ R·src_i + t. Centres both sets, then tp_maths_best_rotation (Horn /
 * Kabsch, always proper). @t in the points' unit. */
G_GNUC_INTERNAL void tp_maths_rigid_fit (const double *src, const double *dst, int n,
    double R[9], double t[3]);

/* ---- homographies of quads ---------------------------------------------------------------- */

/* The homography H (H[8] = 1) from libapriltag's tag square [-1, 1]² with corner i at
 * (-1, 1), (1, 1), (1, -1), (-1, -1) to the 4 points @quad (any unit, usually px): exact,
 * closed form (Heckbert's square-to-quad mapping). FALSE when a corner is not
 * finite or three consecutive corners are collinear to 1e-9 of the squared quad size.
 * (Then @H is untouched.) */
G_GNUC_INTERNAL gboolean tp_maths_quad_homography (const double quad[4][2], double H[9]);

/* The homography H (H[8] = 1) mapping the 4 points @src exactly onto @dst, src[i] -> dst[i]
 * (any units): tp_maths_quad_homography of @dst after the inverse of that of @src. FALSE, @H
 * undefined, when either quad is degenerate as above. */
G_GNUC_INTERNAL gboolean tp_maths_homography_4pt (const double src[4][2],
    const double dst[4][2], double H[9]);

/* @H·(x, y, 1), dehomogenised into @out (no guard: w = 0 gives inf or NaN). */
G_GNUC_INTERNAL void tp_maths_homography_apply (const double H[9], double x, double y,
    double out[2]);

/* The crossing of the diagonals 0–2 and 1–3 of @quad, the image of the tag centre under any
 * homography of the square, into @center (same unit). @center is always written (inf or NaN
 * for parallel diagonals); TRUE when the diagonals cross within both segments, as they do for
 * every convex quad. */
G_GNUC_INTERNAL gboolean tp_maths_quad_center (const double quad[4][2], double center[2]);

/* TRUE when @quad is finite and strictly convex, in either winding: every turn
 * q[i] -> q[i+1] -> q[i+2] bends the way of the quad's signed area and none is straight.
 * Else FALSE, and @bad_corner (may be NULL) receives the corner q[i+1] of the first turn
 * (i = 0..3) that does not (0 when a corner is not finite). */
G_GNUC_INTERNAL gboolean tp_maths_quad_is_convex (const double quad[4][2], int *bad_corner);

/* ---- order statistics -------------------------------------------------------------------- */

/* Order of the kernels below: ascending, NaN after +inf (so NaNs are never the median of a
 * set with fewer than half of them NaN, and a set of NaNs has a NaN median). */

/* The k-th smallest (0-based, 0 <= @k < @n) of the @n values @v, by quickselect in O(n);
 * @v is reordered (partitioned around the result). k = n/2 is the upper median. */
G_GNUC_INTERNAL double tp_maths_select (double *v, int n, int k);

/* Solves A·x = b in place (A n×n row-major, destroyed; b becomes x) by Gaussian elimination
 * with partial pivoting. FALSE if A is singular to working precision. */
G_GNUC_INTERNAL gboolean tp_maths_solve_linear (double *A, double *b, int n);

/* The median of the @n values @v: the middle one for odd n, the mean of the two middle ones
 * for even n (as after sorting). @v is reordered. NaN for n <= 0. */
G_GNUC_INTERNAL double tp_maths_median (double *v, int n);

/* ---- poses ------------------------------------------------------------------------------- */

/* TRUE when all 9 elements of @p->R and 3 of @p->t are finite (no check of orthonormality). */
G_GNUC_INTERNAL gboolean tp_maths_pose_is_finite (const TpPose *p);

/* ---- the frame's bloom ------------------------------------------------------------------- */

/* One camera, one exposure and one focus give nearly one bloom δ for every tag of a frame, but
 * a tag measures its own from a few short inner edges: its estimate scatters, and a tag with
 * no white module next to its border measures none. Shrinks each of the @n tags' own δ @own
 * (px; NaN = not measured) of standard error @sigma (px; NaN or <= 0 = not measured) towards
 * the frame's weighted mean, by how much of its deviation the spread between the tags (beyond
 * their noise) explains: all the way for a uniform frame, not at all where the light or the
 * focus really changes δ across it (empirical Bayes, method of moments). Tags that measured
 * none get the mean. @pooled[i] receives tag i's δ, px; @shared_sd[i] and @own_sd[i] (either
 * may be NULL) the error of @pooled[i] as shared_sd·ε_frame + own_sd·ε_tag, px. FALSE, outputs
 * untouched, when no tag measured its δ. docs/REFINEMENT.md ("The frame's bloom"). */
G_GNUC_INTERNAL gboolean tp_maths_pool_bloom (int n, const double *own, const double *sigma,
    double *pooled, double *shared_sd, double *own_sd);

/* ---- 3-vectors and row-major 3×3 matrices (inline: on the solvers' inner loops) ---- */

/* @out = @A·@B; @out may alias either. */
static inline void
tp_maths_mat3_mul (const double A[9], const double B[9], double out[9])
{
  double C[9];
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++)
      C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
  for (int i = 0; i < 9; i++)
    out[i] = C[i];
}

/* @out = @a × @b; @out must not alias. */
static inline void
tp_maths_cross3 (const double a[3], const double b[3], double out[3])
{
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

static inline double
tp_maths_dot3 (const double a[3], const double b[3])
{
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

G_END_DECLS
