/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-tool-imaging.h — the imaging options tagpose-render and tagpose-fakecam share: the
 * lens (vignetting, glare), the sensor (full well) and the encoding (gamma) of TpRenderParams. */
#pragma once

#include <glib.h>
#include <tagpose/tp-render.h>

/* The options' values. Plain value type. */
typedef struct {
  double vignetting;     /* fall-off at the image corners, 0..1 */
  double glare;          /* share of the light spread by veiling glare, 0..1 */
  double glare_sigma_px; /* its Gaussian's width, px */
  double full_well;      /* linear saturation level, DN, 0 = none */
  double gamma;          /* encoding exponent */
} TpToolImaging;

/* The options, pointing into @o (started at tp_render_params_init's values), for
 * g_option_context_add_main_entries(); @gamma_help describes --gamma. g_free() the array. */
GOptionEntry *tp_tool_imaging_entries (TpToolImaging *o, const char *gamma_help);

/* Checks the values; errors name the option. @max_gamma: the largest --gamma allowed. */
gboolean tp_tool_imaging_check (const TpToolImaging *o, double min_gamma, double max_gamma,
    GError **error);

/* Copies the values into @p. */
void tp_tool_imaging_apply (const TpToolImaging *o, TpRenderParams *p);
