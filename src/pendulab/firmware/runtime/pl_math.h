/* The trigonometry of pendulab's board runtime: sinf, cosf and atan2f computed in IEEE double by the same
 * operations on every target (no C library's own approximations), so that the board, the posix build and
 * `pendulab simulate --controller-from` of a firmware folder compute the same floats to the last bit. The
 * firmware's Makefile binds the exported controller's PL_SIN, PL_COS and PL_ATAN2 to them. */
#ifndef PL_MATH_H
#define PL_MATH_H

float pl_sinf(float x);
float pl_cosf(float x);
float pl_atan2f(float y, float x);

#endif /* PL_MATH_H */
