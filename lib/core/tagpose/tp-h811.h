/* SPDX-License-Identifier: LGPL-2.1-or-later */
/* tp-h811.h — the paper's H-811 set-up, one set of numbers for the libraries, tools and tests.
 *
 * Schempp & Schulz, "High-Precision Absolute Pose Sensing for Parallel Mechanisms", Sensors
 * 2022: the H-811.I2 hexapod, a Daheng MER2-503-36U3M camera with a 35 mm lens on a 10 mm
 * spacer (§4.1, 5.1), calibrated to eq. (18); 9 × 9 tag36h11 tags of 2.4 mm with 1.3 mm gaps
 * (§4.3). Lengths in millimetres, angles in degrees, pixels as named. Preprocessor constants
 * only: no symbols, nothing to link. data/h811-camera.yml and data/h811.lut hold the same
 * camera and array as files.
 *
 * The home distance. The paper gives "a working distance of g = 48 mm", but with eq. (18)'s
 * calibrated pinhole (b = fx · px = 13742.116 px · 3.45 µm = 47.4103 mm) and its printed
 * field of view 13.03 × 10.91 mm, the array is at FOV · b / L = FOV · fx / RES from the
 * projection centre (px cancels): 13.03 mm in x and 10.91 mm in y both round to the printed
 * values only for g in [10.905 · fx / 2048, 13.035 · fx / 2448) = [73.17274, 73.17340) mm, and
 * ε = 10.65 µm and ATA = 47.03 × 42.91 mm come out there too (docs/DESIGN.md, "The H-811
 * numbers"). The middle of that window, 73.17307 mm, to the micrometre: 73.173 mm. (The
 * earlier 13742.116 · 13.03 / 2448 = 73.1453 mm fits FOV_x alone and gives 10.90 mm in y; the
 * 48 mm is a front-of-lens distance, TP_H811_WORKING_DISTANCE_MM, used only by the paper's
 * thin-lens formulas.) tests/test-maths.c checks the window from the constants below.
 */
#pragma once

/* Camera: Daheng MER2-503-36U3M, mono, global shutter (§4.1). */
#define TP_H811_RES_X 2448                 /* px */
#define TP_H811_RES_Y 2048                 /* px */
#define TP_H811_PIXEL_MM 3.45e-3           /* pixel pitch, mm */

/* Calibration, eq. (18): fx = fy, principal point at RES/2 (OpenCV pixels), no distortion. */
#define TP_H811_FX_PX 13742.116            /* px */
#define TP_H811_CX_PX 1224.0               /* px */
#define TP_H811_CY_PX 1024.0               /* px */
/* The pinhole's image distance b = fx · px, mm (47.4103). */
#define TP_H811_IMAGE_DISTANCE_MM (TP_H811_FX_PX * TP_H811_PIXEL_MM)

/* Lens: LCM-10MP-35MM-F2.8-1.5-ND1 on a 10 mm spacer (§4.1, 4.4). */
#define TP_H811_FOCAL_MM 35.0              /* nominal focal length, mm */
#define TP_H811_SPACER_MM 10.0             /* mm */
/* The paper's "working distance g = 48 mm" with the spacer: a distance from the lens front
 * (docs/DESIGN.md), the input of its thin-lens eq. (4), not the pinhole's distance. */
#define TP_H811_WORKING_DISTANCE_MM 48.0

/* The printed field of view at home (§4.3), mm. */
#define TP_H811_FOV_X_MM 13.03
#define TP_H811_FOV_Y_MM 10.91

/* Home: the array's distance from eq. (18)'s projection centre with the hexapod at z = 0, mm
 * (derivation above). The home pose is the array centred on the optical axis at this z,
 * unrotated. */
#define TP_H811_HOME_DISTANCE_MM 73.173

/* Array (§4.3): 9 × 9 tags of family tag36h11, ids 0..80 row by row, on a 35 mm plate. */
#define TP_H811_FAMILY "tag36h11"
#define TP_H811_ROWS 9
#define TP_H811_COLS 9
#define TP_H811_TAG_MM 2.4                 /* edge of the black square, mm */
#define TP_H811_GAP_MM 1.3                 /* between neighbouring squares, mm */
#define TP_H811_PLATE_MM 35.0              /* edge of the square plate, mm */

/* The hexapod's travel about home (§5.1): ±mm along x, y, z, ±degrees about x, y, z. */
#define TP_H811_TRAVEL_X_MM 17.0
#define TP_H811_TRAVEL_Y_MM 16.0
#define TP_H811_TRAVEL_Z_MM 6.5
#define TP_H811_TRAVEL_RX_DEG 10.0
#define TP_H811_TRAVEL_RY_DEG 10.0
#define TP_H811_TRAVEL_RZ_DEG 21.0
