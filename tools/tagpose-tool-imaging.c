/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-tool-imaging.c — the imaging options tagpose-render and tagpose-fakecam share. */
#include "tagpose-tool-imaging.h"
#include "tagpose-tool.h"

#include <math.h>

GOptionEntry *
tp_tool_imaging_entries (TpToolImaging *o, const char *gamma_help)
{
  TpRenderParams p;
  const GOptionEntry entries[] = {
    { "vignetting", 0, 0, G_OPTION_ARG_DOUBLE, &o->vignetting,
      "Fall-off of the light at the image corners, 0..1: 1 - V*(r/r_corner)^2 (default 0)", "V" },
    { "glare", 0, 0, G_OPTION_ARG_DOUBLE, &o->glare,
      "Share of the light spread by veiling glare, 0..1 (default 0)", "SHARE" },
    { "glare-sigma", 0, 0, G_OPTION_ARG_DOUBLE, &o->glare_sigma_px,
      "Width of the glare's Gaussian, px (default 50)", "PX" },
    { "full-well", 0, 0, G_OPTION_ARG_DOUBLE, &o->full_well,
      "Linear level at which the sensor saturates, DN; 0 = only the 8 bits clip (default 0)",
      "DN" },
    { "gamma", 0, 0, G_OPTION_ARG_DOUBLE, &o->gamma, gamma_help, "GAMMA" },
    { NULL },
  };

  tp_render_params_init (&p);
  o->vignetting = p.vignetting;
  o->glare = p.glare;
  o->glare_sigma_px = p.glare_sigma_px;
  o->full_well = p.full_well;
  o->gamma = p.gamma;
  return g_memdup2 (entries, sizeof (entries));
}

gboolean
tp_tool_imaging_check (const TpToolImaging *o, double min_gamma, double max_gamma,
    GError **error)
{
  if (!(o->vignetting >= 0.0 && o->vignetting <= 1.0))
    return tp_tool_bad_option (error, "--vignetting", "must be in 0..1 (got %g)", o->vignetting);
  if (!(o->glare >= 0.0 && o->glare <= 1.0))
    return tp_tool_bad_option (error, "--glare", "must be in 0..1 (got %g)", o->glare);
  if (!(o->glare_sigma_px > 0.0 && o->glare_sigma_px <= 1000.0))
    return tp_tool_bad_option (error, "--glare-sigma", "must be in (0, 1000] px (got %g)",
        o->glare_sigma_px);
  if (!(o->full_well >= 0.0 && isfinite (o->full_well)))
    return tp_tool_bad_option (error, "--full-well", "must be >= 0 (got %g)", o->full_well);
  if (!(o->gamma >= min_gamma && o->gamma <= max_gamma && o->gamma > 0.0))
    return tp_tool_bad_option (error, "--gamma", "must be in %g .. %g (got %g)", min_gamma,
        max_gamma, o->gamma);
  return TRUE;
}

void
tp_tool_imaging_apply (const TpToolImaging *o, TpRenderParams *p)
{
  p->vignetting = o->vignetting;
  p->glare = o->glare;
  p->glare_sigma_px = o->glare_sigma_px;
  p->full_well = o->full_well;
  p->gamma = o->gamma;
}
