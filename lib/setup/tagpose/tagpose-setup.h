/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tagpose-setup.h — libtagpose-setup: what is done once before measuring: sizing the set-up
 * (paper eqs. 3-10), printable array drawings, camera and array calibration (pkg-config
 * tagpose-setup). Drawings and calibration are optional features of the build; their headers
 * are installed only when built. */
#pragma once

#include <tagpose/tagpose.h>
#include <tagpose/tp-design.h>
