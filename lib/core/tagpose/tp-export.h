/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-export.h — TP_API marks the functions a tagpose library exports; everything else is
 * built with -fvisibility=hidden and stays inside its library. */
#pragma once

#if defined(__GNUC__)
#define TP_API __attribute__ ((visibility ("default"))) extern
#else
#define TP_API extern
#endif
