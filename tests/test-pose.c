/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* test-pose.c — rigid transforms and rotation conversions. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tp-test-util.h"
#include <tagpose/tp-pose.h>

#define N_RANDOM 2000

static double
gauss (GRand *rng)
{
  /* Box–Muller; 1 - u keeps the logarithm finite. */
  double u = 1.0 - g_rand_double (rng), v = g_rand_double (rng);
  return sqrt (-2.0 * log (u)) * cos (2.0 * G_PI * v);
}

/* A uniformly distributed rotation (normalised 4-D Gaussian). */
static void
random_rotation (GRand *rng, double R[9], double q_out[4])
{
  double q[4];
  for (int i = 0; i < 4; i++)
    q[i] = gauss (rng);
  tp_rot_from_quat (q, R);
  if (q_out != NULL)
    memcpy (q_out, q, sizeof q);
}

static double
mat_max_diff (const double *A, const double *B, int n)
{
  double m = 0.0;
  for (int i = 0; i < n; i++)
    m = fmax (m, fabs (A[i] - B[i]));
  return m;
}

static double
det3 (const double R[9])
{
  return R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6])
      + R[2] * (R[3] * R[7] - R[4] * R[6]);
}

/* max |R^T R - I| and |det R - 1|: how far @R is from a proper rotation. */
static double
rotation_defect (const double R[9])
{
  double m = fabs (det3 (R) - 1.0);
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double d = R[i] * R[j] + R[3 + i] * R[3 + j] + R[6 + i] * R[6 + j];
      m = fmax (m, fabs (d - (i == j ? 1.0 : 0.0)));
    }
  return m;
}

static void
test_quat_round_trip (void **state)
{
  GRand *rng = g_rand_new_with_seed (1);
  for (int k = 0; k < N_RANDOM; k++) {
    double R[9], q_in[4], q[4], R2[9], n = 0.0, sign;
    random_rotation (rng, R, q_in);
    assert_true (rotation_defect (R) < 1e-14);
    tp_rot_to_quat (R, q);
    assert_true (q[0] >= 0.0);
    assert_double_near (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-15);
    for (int i = 0; i < 4; i++)
      n += q_in[i] * q_in[i];
    sign = q_in[0] >= 0 ? 1.0 : -1.0;
    for (int i = 0; i < 4; i++)
      assert_double_near (q[i], sign * q_in[i] / sqrt (n), 1e-14);
    tp_rot_from_quat (q, R2);
    assert_true (mat_max_diff (R, R2, 9) < 1e-15 * 4);
  }
  g_rand_free (rng);
}

static void
test_quat_not_normalised_and_sign (void **state)
{
  double q[4] = { 2.0, 0.0, 0.0, 2.0 };   /* 90° about z, norm 2 */
  double Rz90[9] = { 0, -1, 0, 1, 0, 0, 0, 0, 1 };
  double R[9], qn[4] = { -1.0, 0.0, 0.0, -1.0 }, back[4];

  tp_rot_from_quat (q, R);
  assert_true (mat_max_diff (R, Rz90, 9) < 1e-15);
  /* -q is the same rotation; output is w >= 0 */
  tp_rot_from_quat (qn, R);
  assert_true (mat_max_diff (R, Rz90, 9) < 1e-15);
  tp_rot_to_quat (R, back);
  assert_double_near (back[0], sqrt (0.5), 1e-15);
  assert_double_near (back[3], sqrt (0.5), 1e-15);
}

static void
test_quat_half_turn (void **state)
{
  /* w = 0: the output must still be canonical (first non-zero component positive). */
  double R[9] = { -1, 0, 0, 0, 1, 0, 0, 0, -1 };   /* 180° about y */
  double q[4];
  tp_rot_to_quat (R, q);
  assert_double_near (q[0], 0.0, 1e-16);
  assert_double_near (q[1], 0.0, 1e-16);
  assert_double_near (q[2], 1.0, 1e-16);
  assert_double_near (q[3], 0.0, 1e-16);
}

static void
check_rvec_round_trip (const double r[3], double tol)
{
  double R[9], back[3], R2[9];
  tp_rot_from_rvec (r, R);
  assert_true (rotation_defect (R) < 1e-14);
  tp_rot_to_rvec (R, back);
  tp_rot_from_rvec (back, R2);
  assert_true (mat_max_diff (R, R2, 9) < 1e-14);
  /* |r| <= pi: the vector itself comes back */
  for (int i = 0; i < 3; i++)
    assert_double_near (back[i], r[i], tol);
}

static void
test_rvec_round_trip (void **state)
{
  GRand *rng = g_rand_new_with_seed (2);
  for (int k = 0; k < N_RANDOM; k++) {
    double axis[3], n = 0.0, angle, r[3];
    for (int i = 0; i < 3; i++) {
      axis[i] = gauss (rng);
      n += axis[i] * axis[i];
    }
    /* angles over (0, pi), with many tiny ones */
    angle = k % 4 == 0 ? pow (10.0, -12.0 + 11.0 * g_rand_double (rng))
        : G_PI * g_rand_double (rng) * 0.999999;
    for (int i = 0; i < 3; i++)
      r[i] = axis[i] / sqrt (n) * angle;
    check_rvec_round_trip (r, 1e-13 * fmax (1.0, 1.0 / (G_PI - angle)));
  }
  g_rand_free (rng);
}

static void
test_rvec_small_exact (void **state)
{
  /* Near 0 the relative accuracy must stay: 1e-10 rad about x. */
  double r[3] = { 1e-10, 0.0, 0.0 }, R[9], back[3];
  double zero[3] = { 0, 0, 0 };
  tp_rot_from_rvec (r, R);
  assert_double_near (R[7], 1e-10, 1e-26);
  assert_double_near (R[5], -1e-10, 1e-26);
  tp_rot_to_rvec (R, back);
  assert_double_near (back[0], 1e-10, 1e-24);
  assert_double_near (back[1], 0.0, 1e-30);
  tp_rot_from_rvec (zero, R);
  tp_rot_to_rvec (R, back);
  for (int i = 0; i < 3; i++) {
    assert_double_near (back[i], 0.0, 0.0);
    for (int j = 0; j < 3; j++)
      assert_double_near (R[3 * i + j], i == j ? 1.0 : 0.0, 0.0);
  }
}

static void
test_rvec_near_pi (void **state)
{
  double s = 1.0 / sqrt (3.0);
  double angles[] = { G_PI, G_PI - 1e-6, G_PI - 1e-10 };
  for (unsigned a = 0; a < G_N_ELEMENTS (angles); a++) {
    double r[3] = { s * angles[a], -s * angles[a], s * angles[a] }, R[9], back[3], n;
    tp_rot_from_rvec (r, R);
    tp_rot_to_rvec (R, back);
    n = sqrt (back[0] * back[0] + back[1] * back[1] + back[2] * back[2]);
    assert_double_near (n, angles[a], 1e-14);
    /* At exactly pi, r and -r are the same rotation; below pi the sign is fixed. */
    if (angles[a] < G_PI) {
      for (int i = 0; i < 3; i++)
        assert_double_near (back[i], r[i], 1e-9);
    } else {
      for (int i = 0; i < 3; i++)
        assert_double_near (fabs (back[i]), fabs (r[i]), 1e-14);
    }
  }
}

static void
test_known_axes (void **state)
{
  const double h = G_PI / 2.0, c = sqrt (0.5);
  const double Rx[9] = { 1, 0, 0, 0, 0, -1, 0, 1, 0 };
  const double Ry[9] = { 0, 0, 1, 0, 1, 0, -1, 0, 0 };
  const double Rz[9] = { 0, -1, 0, 1, 0, 0, 0, 0, 1 };
  const double *expect[3] = { Rx, Ry, Rz };

  for (int axis = 0; axis < 3; axis++) {
    double e[3] = { 0, 0, 0 }, R[9], q[4] = { c, 0, 0, 0 }, rv[3], ang[3];
    e[axis] = h;
    tp_rot_from_euler (e[0], e[1], e[2], R);
    assert_true (mat_max_diff (R, expect[axis], 9) < 1e-15);
    tp_rot_from_rvec (e, R);
    assert_true (mat_max_diff (R, expect[axis], 9) < 1e-15);
    q[axis + 1] = c;
    tp_rot_from_quat (q, R);
    assert_true (mat_max_diff (R, expect[axis], 9) < 1e-15);

    tp_rot_to_rvec (expect[axis], rv);
    assert_true (mat_max_diff (rv, e, 3) < 1e-15);
    tp_rot_to_quat (expect[axis], q);
    assert_double_near (q[0], c, 1e-15);
    assert_double_near (q[axis + 1], c, 1e-15);
    /* rotating the next axis: x -> y, y -> z, z -> x */
    {
      double v[3] = { 0, 0, 0 }, out[3], want[3] = { 0, 0, 0 };
      v[(axis + 1) % 3] = 1.0;
      want[(axis + 2) % 3] = 1.0;
      tp_rot_apply (expect[axis], v, out);
      assert_true (mat_max_diff (out, want, 3) < 1e-15);
    }
    if (axis != 1) {
      tp_rot_to_euler (expect[axis], &ang[0], &ang[1], &ang[2]);
      assert_true (mat_max_diff (ang, e, 3) < 1e-15);
    }
  }
}

static void
test_euler_order (void **state)
{
  /* R = Rz·Ry·Rx: compose the elementary rotations explicitly. */
  double rx = 0.3, ry = -0.7, rz = 2.1, R[9];
  double ex[3] = { rx, 0, 0 }, ey[3] = { 0, ry, 0 }, ez[3] = { 0, 0, rz };
  TpPose px, py, pz, p;
  tp_pose_identity (&px);
  tp_pose_identity (&py);
  tp_pose_identity (&pz);
  tp_rot_from_rvec (ex, px.R);
  tp_rot_from_rvec (ey, py.R);
  tp_rot_from_rvec (ez, pz.R);
  tp_pose_compose (&py, &px, &p);
  tp_pose_compose (&pz, &p, &p);
  tp_rot_from_euler (rx, ry, rz, R);
  assert_true (mat_max_diff (R, p.R, 9) < 1e-15);
}

/* Differences of angles wrap into (−180, 180]: both ends, whole turns, small ones. */
static void
test_angle_wrap (void **state)
{
  const double cases[][2] = {
    { 0.0, 0.0 }, { 0.5, 0.5 }, { -0.5, -0.5 }, { 180.0, 180.0 }, { -180.0, 180.0 },
    { 190.0, -170.0 }, { -190.0, 170.0 }, { 359.5, -0.5 }, { 540.0, 180.0 }, { -540.0, 180.0 },
    { 720.25, 0.25 }, { -179.75, -179.75 },
  };
  for (guint i = 0; i < G_N_ELEMENTS (cases); i++) {
    double got = tp_angle_wrap_deg (cases[i][0]);
    if (!(fabs (got - cases[i][1]) <= 1e-12))
      fail_msg ("wrap %.17g: %.17g, expected %.17g", cases[i][0], got, cases[i][1]);
  }
}

static void
test_euler_round_trip (void **state)
{
  GRand *rng = g_rand_new_with_seed (3);
  for (int k = 0; k < N_RANDOM; k++) {
    double R[9], R2[9], rx, ry, rz;
    random_rotation (rng, R, NULL);
    tp_rot_to_euler (R, &rx, &ry, &rz);
    assert_true (rx > -G_PI && rx <= G_PI);
    assert_true (rz > -G_PI && rz <= G_PI);
    assert_true (ry >= -G_PI / 2 && ry <= G_PI / 2);
    tp_rot_from_euler (rx, ry, rz, R2);
    assert_true (mat_max_diff (R, R2, 9) < 1e-14);
  }
  /* angles inside the canonical ranges come back unchanged */
  for (int k = 0; k < N_RANDOM; k++) {
    /* |ry| up to 89.4°, where rx and rz are still well conditioned */
    double e[3] = { G_PI * (2 * g_rand_double (rng) - 1), 1.56 * (2 * g_rand_double (rng) - 1),
      G_PI * (2 * g_rand_double (rng) - 1) }, R[9], back[3];
    tp_rot_from_euler (e[0], e[1], e[2], R);
    tp_rot_to_euler (R, &back[0], &back[1], &back[2]);
    assert_true (mat_max_diff (back, e, 3) < 1e-12);
  }
  g_rand_free (rng);
}

static void
test_euler_gimbal_lock (void **state)
{
  double signs[2] = { 1.0, -1.0 };
  for (int s = 0; s < 2; s++) {
    double R[9], R2[9], rx, ry, rz;
    tp_rot_from_euler (0.4, signs[s] * G_PI / 2, -1.1, R);
    tp_rot_to_euler (R, &rx, &ry, &rz);
    assert_double_near (rx, 0.0, 0.0);
    assert_double_near (ry, signs[s] * G_PI / 2, 1e-15);
    tp_rot_from_euler (rx, ry, rz, R2);
    assert_true (mat_max_diff (R, R2, 9) < 1e-15 * 4);
    /* only rz ∓ rx is determined: -1.1 ∓ 0.4 */
    assert_double_near (rz, -1.1 - signs[s] * 0.4, 1e-15 * 4);
  }
  /* close to, but not at, gimbal lock the matrix still round-trips */
  for (int e = 4; e <= 11; e++) {
    double R[9], R2[9], rx, ry, rz;
    tp_rot_from_euler (0.4, G_PI / 2 - pow (10.0, -e), -1.1, R);
    tp_rot_to_euler (R, &rx, &ry, &rz);
    tp_rot_from_euler (rx, ry, rz, R2);
    assert_true (mat_max_diff (R, R2, 9) < 1e-14);
  }
}

static void
random_pose (GRand *rng, TpPose *p)
{
  random_rotation (rng, p->R, NULL);
  for (int i = 0; i < 3; i++)
    p->t[i] = 100.0 * gauss (rng);
}

static void
test_compose_invert (void **state)
{
  GRand *rng = g_rand_new_with_seed (4);
  for (int k = 0; k < 200; k++) {
    TpPose a, b, ab, inv, id, tmp;
    double x[3] = { gauss (rng), gauss (rng), gauss (rng) }, y1[3], y2[3];
    random_pose (rng, &a);
    random_pose (rng, &b);
    tp_pose_compose (&a, &b, &ab);
    /* (a∘b)(x) = a(b(x)) */
    tp_pose_apply (&b, x, y1);
    tp_pose_apply (&a, y1, y1);
    tp_pose_apply (&ab, x, y2);
    assert_true (mat_max_diff (y1, y2, 3) < 1e-12);
    /* a ∘ a⁻¹ = id, also with aliasing */
    tp_pose_invert (&a, &inv);
    tp_pose_compose (&a, &inv, &id);
    assert_true (mat_max_diff (id.R, (double[9]) { 1, 0, 0, 0, 1, 0, 0, 0, 1 }, 9) < 1e-15 * 4);
    assert_true (mat_max_diff (id.t, (double[3]) { 0, 0, 0 }, 3) < 1e-12);
    tmp = a;
    tp_pose_invert (&tmp, &tmp);
    assert_true (mat_max_diff (tmp.R, inv.R, 9) == 0.0 && mat_max_diff (tmp.t, inv.t, 3) == 0.0);
    tmp = a;
    tp_pose_compose (&tmp, &b, &tmp);
    assert_true (mat_max_diff (tmp.R, ab.R, 9) == 0.0 && mat_max_diff (tmp.t, ab.t, 3) == 0.0);
    tmp = b;
    tp_pose_compose (&a, &tmp, &tmp);
    assert_true (mat_max_diff (tmp.R, ab.R, 9) == 0.0 && mat_max_diff (tmp.t, ab.t, 3) == 0.0);
    /* (a∘b)⁻¹ = b⁻¹∘a⁻¹ */
    {
      TpPose binv, lhs, rhs;
      tp_pose_invert (&b, &binv);
      tp_pose_invert (&ab, &lhs);
      tp_pose_compose (&binv, &inv, &rhs);
      assert_true (mat_max_diff (lhs.R, rhs.R, 9) < 1e-14);
      assert_true (mat_max_diff (lhs.t, rhs.t, 3) < 1e-11);
    }
    /* in-place apply */
    memcpy (y1, x, sizeof x);
    tp_rot_apply (a.R, y1, y1);
    tp_rot_apply (a.R, x, y2);
    assert_true (mat_max_diff (y1, y2, 3) == 0.0);
  }
  g_rand_free (rng);
}

static void
test_angle_between (void **state)
{
  GRand *rng = g_rand_new_with_seed (5);
  double angles[] = { 0.0, 1e-12, 1e-7, 0.5, 3.0, G_PI - 1e-9, G_PI };
  for (unsigned a = 0; a < G_N_ELEMENTS (angles); a++) {
    double Ra[9], Rb[9], D[9], n = 0.0, r[3];
    TpPose pa, pd, pb;
    random_rotation (rng, Ra, NULL);
    for (int i = 0; i < 3; i++) {
      r[i] = gauss (rng);
      n += r[i] * r[i];
    }
    for (int i = 0; i < 3; i++)
      r[i] *= angles[a] / sqrt (n);
    tp_rot_from_rvec (r, D);
    tp_pose_identity (&pa);
    tp_pose_identity (&pd);
    memcpy (pa.R, Ra, sizeof Ra);
    memcpy (pd.R, D, sizeof D);
    tp_pose_compose (&pa, &pd, &pb);
    memcpy (Rb, pb.R, sizeof Rb);
    /* relative accuracy near 0, absolute 1e-14 elsewhere */
    assert_double_near (tp_rot_angle_between (Ra, Rb), angles[a], fmax (1e-14, angles[a] * 1e-6));
    assert_double_near (tp_rot_angle_between (Rb, Ra), angles[a], fmax (1e-14, angles[a] * 1e-6));
  }
  g_rand_free (rng);
}

static void
test_orthonormalize (void **state)
{
  GRand *rng = g_rand_new_with_seed (6);
  for (int k = 0; k < 500; k++) {
    double R[9], M[9], Q[9], H[9];
    double eps = k % 2 ? 1e-3 : 1e-9;
    random_rotation (rng, R, NULL);
    for (int i = 0; i < 9; i++)
      M[i] = R[i] + eps * gauss (rng);
    memcpy (Q, M, sizeof M);
    tp_rot_orthonormalize (Q);
    assert_true (rotation_defect (Q) < 1e-14);
    /* the polar factor: Q^T M is symmetric */
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) {
        H[3 * i + j] = 0.0;
        for (int l = 0; l < 3; l++)
          H[3 * i + j] += Q[3 * l + i] * M[3 * l + j];
      }
    assert_double_near (H[1], H[3], 1e-14);
    assert_double_near (H[2], H[6], 1e-14);
    assert_double_near (H[5], H[7], 1e-14);
    assert_true (mat_max_diff (Q, R, 9) < 10 * eps);
    /* an exact rotation is left (numerically) alone */
    memcpy (Q, R, sizeof R);
    tp_rot_orthonormalize (Q);
    assert_true (mat_max_diff (Q, R, 9) < 1e-15 * 4);
  }
  g_rand_free (rng);
}

static void
test_orthonormalize_improper (void **state)
{
  /* det < 0: SVD diag(3,2,1)·diag(1,1,-1), nearest proper rotation is the identity */
  double M[9] = { 3, 0, 0, 0, 2, 0, 0, 0, -1 };
  double I[9] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
  double Z[9] = { 0 };
  tp_rot_orthonormalize (M);
  assert_true (mat_max_diff (M, I, 9) < 1e-15);
  /* a degenerate input still gives a proper rotation */
  tp_rot_orthonormalize (Z);
  assert_true (rotation_defect (Z) < 1e-15);
}

static void
test_xyz_euler_deg (void **state)
{
  TpPose p;
  double xyz[3], e[3];
  tp_pose_from_xyz_euler_deg (1.5, -2.25, 48.0, 10.0, -5.0, 21.0, &p);
  tp_pose_to_xyz_euler_deg (&p, xyz, e);
  assert_double_near (xyz[0], 1.5, 0.0);
  assert_double_near (xyz[1], -2.25, 0.0);
  assert_double_near (xyz[2], 48.0, 0.0);
  assert_double_near (e[0], 10.0, 1e-12);
  assert_double_near (e[1], -5.0, 1e-12);
  assert_double_near (e[2], 21.0, 1e-12);
  /* rz = 90°: x axis to y axis */
  tp_pose_from_xyz_euler_deg (0, 0, 0, 0, 0, 90.0, &p);
  assert_double_near (p.R[3], 1.0, 1e-15);
  /* NULL outputs are allowed */
  tp_pose_to_xyz_euler_deg (&p, NULL, e);
  assert_double_near (e[2], 90.0, 1e-13);
  tp_pose_to_xyz_euler_deg (&p, xyz, NULL);
  assert_double_near (xyz[0], 0.0, 0.0);
}

int
main (void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test (test_quat_round_trip),
    cmocka_unit_test (test_quat_not_normalised_and_sign),
    cmocka_unit_test (test_quat_half_turn),
    cmocka_unit_test (test_rvec_round_trip),
    cmocka_unit_test (test_rvec_small_exact),
    cmocka_unit_test (test_rvec_near_pi),
    cmocka_unit_test (test_known_axes),
    cmocka_unit_test (test_euler_order),
    cmocka_unit_test (test_angle_wrap),
    cmocka_unit_test (test_euler_round_trip),
    cmocka_unit_test (test_euler_gimbal_lock),
    cmocka_unit_test (test_compose_invert),
    cmocka_unit_test (test_angle_between),
    cmocka_unit_test (test_orthonormalize),
    cmocka_unit_test (test_orthonormalize_improper),
    cmocka_unit_test (test_xyz_euler_deg),
  };
  return cmocka_run_group_tests (tests, NULL, NULL);
}
