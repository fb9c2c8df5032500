/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-pose.c — rigid transforms and rotation conversions (radians, row-major 3×3). */
#include <tagpose/tp-pose.h>
#include "tp-maths.h"

#include <math.h>
#include <string.h>

static const char *const axis_names[TP_N_AXES] = { "x", "y", "z", "rx", "ry", "rz" };

gboolean
tp_axis_from_name (const char *name, TpAxis *axis)
{
  for (int i = 0; name != NULL && i < TP_N_AXES; i++) {
    if (g_ascii_strcasecmp (name, axis_names[i]) == 0) {
      *axis = (TpAxis) i;
      return TRUE;
    }
  }
  return FALSE;
}

const char *
tp_axis_name (TpAxis axis)
{
  g_return_val_if_fail ((guint) axis < TP_N_AXES, NULL);
  return axis_names[axis];
}

void
tp_pose_identity (TpPose *p)
{
  static const TpPose identity = {
    .R = { 1, 0, 0, 0, 1, 0, 0, 0, 1 },
    .t = { 0, 0, 0 },
  };
  *p = identity;
}


static void
mat3_transpose (const double A[9], double out[9])
{
  double T[9];
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++)
      T[3 * c + r] = A[3 * r + c];
  memcpy (out, T, sizeof T);
}

void
tp_rot_apply (const double R[9], const double x[3], double out[3])
{
  double y[3];
  for (int r = 0; r < 3; r++)
    y[r] = R[3 * r] * x[0] + R[3 * r + 1] * x[1] + R[3 * r + 2] * x[2];
  memcpy (out, y, sizeof y);
}

void
tp_pose_apply (const TpPose *p, const double x[3], double out[3])
{
  tp_rot_apply (p->R, x, out);
  for (int i = 0; i < 3; i++)
    out[i] += p->t[i];
}

void
tp_pose_compose (const TpPose *a, const TpPose *b, TpPose *out)
{
  TpPose c;
  tp_maths_mat3_mul (a->R, b->R, c.R);
  tp_pose_apply (a, b->t, c.t);
  *out = c;
}

void
tp_pose_invert (const TpPose *p, TpPose *out)
{
  TpPose inv;
  mat3_transpose (p->R, inv.R);
  tp_rot_apply (inv.R, p->t, inv.t);
  for (int i = 0; i < 3; i++)
    inv.t[i] = -inv.t[i];
  *out = inv;
}

void
tp_rot_from_euler (double rx, double ry, double rz, double R[9])
{
  double sx = sin (rx), cx = cos (rx);
  double sy = sin (ry), cy = cos (ry);
  double sz = sin (rz), cz = cos (rz);

  R[0] = cz * cy;
  R[1] = cz * sy * sx - sz * cx;
  R[2] = cz * sy * cx + sz * sx;
  R[3] = sz * cy;
  R[4] = sz * sy * sx + cz * cx;
  R[5] = sz * sy * cx - cz * sx;
  R[6] = -sy;
  R[7] = cy * sx;
  R[8] = cy * cx;
}

/* atan2 mapped from [-pi, pi] to (-pi, pi]. */
static double
angle_half_open (double y, double x)
{
  double a = atan2 (y, x);
  return a <= -G_PI ? G_PI : a;
}

void
tp_rot_to_euler (const double R[9], double *rx, double *ry, double *rz)
{
  /* cos(ry) below this is numerically gimbal lock: rx and rz are then not separable. */
  const double gimbal_cos = 1e-12;
  double cy = hypot (R[7], R[8]);
  double x, sx, cx;

  x = cy < gimbal_cos ? 0.0 : angle_half_open (R[7], R[8]);
  sx = sin (x);
  cx = cos (x);
  *rx = x;
  *ry = atan2 (-R[6], cy);
  /* rz from the large entries given rx (M. Day, "Extracting Euler angles from a rotation
   * matrix"), so the angles reproduce R even close to gimbal lock. */
  *rz = angle_half_open (sx * R[2] - cx * R[1], cx * R[4] - sx * R[5]);
}

void
tp_rot_from_quat (const double q[4], double R[9])
{
  tp_maths_quat_to_rot (q, R);
}

/* Makes @q unit and canonical: w > 0, or for w = 0 the first non-zero component positive, so
 * that q and -q give the same output. */
static void
quat_canonicalize (double q[4])
{
  double n = sqrt (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  int lead = 0;

  while (lead < 3 && q[lead] == 0.0)
    lead++;
  if (q[lead] < 0)
    n = -n;
  for (int i = 0; i < 4; i++)
    q[i] /= n;
}

void
tp_rot_to_quat (const double R[9], double q[4])
{
  /* Shepperd (1978): divide by the largest of 4w², 4x², 4y², 4z², never by a small number. */
  double tr = R[0] + R[4] + R[8];

  if (tr >= R[0] && tr >= R[4] && tr >= R[8]) {
    double s = 2.0 * sqrt (1.0 + tr);   /* 4w */
    q[0] = 0.25 * s;
    q[1] = (R[7] - R[5]) / s;
    q[2] = (R[2] - R[6]) / s;
    q[3] = (R[3] - R[1]) / s;
  } else if (R[0] >= R[4] && R[0] >= R[8]) {
    double s = 2.0 * sqrt (fmax (0.0, 1.0 + R[0] - R[4] - R[8]));   /* 4x */
    q[0] = (R[7] - R[5]) / s;
    q[1] = 0.25 * s;
    q[2] = (R[1] + R[3]) / s;
    q[3] = (R[2] + R[6]) / s;
  } else if (R[4] >= R[8]) {
    double s = 2.0 * sqrt (fmax (0.0, 1.0 + R[4] - R[0] - R[8]));   /* 4y */
    q[0] = (R[2] - R[6]) / s;
    q[1] = (R[1] + R[3]) / s;
    q[2] = 0.25 * s;
    q[3] = (R[5] + R[7]) / s;
  } else {
    double s = 2.0 * sqrt (fmax (0.0, 1.0 + R[8] - R[0] - R[4]));   /* 4z */
    q[0] = (R[3] - R[1]) / s;
    q[1] = (R[2] + R[6]) / s;
    q[2] = (R[5] + R[7]) / s;
    q[3] = 0.25 * s;
  }
  quat_canonicalize (q);
}

void
tp_rot_from_rvec (const double r[3], double R[9])
{
  double th2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
  double th = sqrt (th2);
  double a, b;   /* R = I + a·[r]× + b·[r]×² */
  double K[9] = { 0, -r[2], r[1], r[2], 0, -r[0], -r[1], r[0], 0 };
  double K2[9];

  if (th < 1e-4) {
    /* Taylor series; the next terms are below 1e-18. */
    a = 1.0 - th2 / 6.0;
    b = 0.5 - th2 / 24.0;
  } else {
    double sh = sin (0.5 * th);
    a = sin (th) / th;
    b = 2.0 * sh * sh / th2;   /* (1 - cos θ)/θ² without cancellation */
  }
  tp_maths_mat3_mul (K, K, K2);
  for (int i = 0; i < 9; i++)
    R[i] = a * K[i] + b * K2[i] + (i % 4 == 0 ? 1.0 : 0.0);
}

/* Rotation vector of the unit quaternion @q with q[0] >= 0: accurate at 0 and at pi because
 * the angle comes from atan2 of sin(θ/2) and cos(θ/2). */
static void
quat_to_rvec (const double q[4], double r[3])
{
  double s = sqrt (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  double f = s > 0.0 ? 2.0 * atan2 (s, q[0]) / s : 2.0;
  for (int i = 0; i < 3; i++)
    r[i] = f * q[i + 1];
}

void
tp_rot_to_rvec (const double R[9], double r[3])
{
  double q[4];
  tp_rot_to_quat (R, q);
  quat_to_rvec (q, r);
}

double
tp_rot_angle_between (const double Ra[9], const double Rb[9])
{
  double RaT[9], D[9], q[4];
  mat3_transpose (Ra, RaT);
  tp_maths_mat3_mul (RaT, Rb, D);
  tp_rot_to_quat (D, q);
  return 2.0 * atan2 (sqrt (q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), q[0]);
}

void
tp_rot_orthonormalize (double R[9])
{
  /* The rotation nearest to M in the Frobenius norm maximises tr(R(q)ᵀ·M) = qᵀ·N·q over unit
   * quaternions (Horn 1987, Bar-Itzhack 2000): the top eigenvector of the symmetric N. Unlike
   * the polar iteration R <- (R + R^-T)/2 this always yields a proper rotation, also for
   * det(M) <= 0. */
  tp_maths_rotation_from_correlation (R, R);
}

void
tp_pose_from_xyz_euler_deg (double x, double y, double z,
    double rx_deg, double ry_deg, double rz_deg, TpPose *out)
{
  const double rad = G_PI / 180.0;
  tp_rot_from_euler (rx_deg * rad, ry_deg * rad, rz_deg * rad, out->R);
  out->t[0] = x;
  out->t[1] = y;
  out->t[2] = z;
}

double
tp_angle_wrap_deg (double deg)
{
  deg = fmod (deg, 360.0);
  if (deg > 180.0)
    deg -= 360.0;
  else if (deg <= -180.0)
    deg += 360.0;
  return deg;
}

void
tp_pose_to_xyz_euler_deg (const TpPose *p, double xyz[3], double euler_deg[3])
{
  const double deg = 180.0 / G_PI;
  if (xyz != NULL)
    memcpy (xyz, p->t, sizeof p->t);
  if (euler_deg != NULL) {
    tp_rot_to_euler (p->R, &euler_deg[0], &euler_deg[1], &euler_deg[2]);
    for (int i = 0; i < 3; i++)
      euler_deg[i] *= deg;
  }
}
