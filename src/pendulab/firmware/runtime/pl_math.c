/* pl_math.h: reduction to [-pi/4, pi/4] by the nearest multiple of pi/2 (two-part Cody-Waite constant),
 * Taylor polynomials to x^13 / x^14 (error below 3e-14 there), atan by two half-angle steps to |t| < 0.2
 * and its series to t^21; only +, -, *, / and sqrt, which IEEE 754 rounds the same everywhere. Accurate to
 * the float's rounding for |x| < 1e6 rad; NaN beyond 1e9. */
#include "pl_math.h"

#include <math.h>

static const double PIO2_HI = 1.5707963267341256e+00;  /* pi/2 to 33 bits */
static const double PIO2_LO = 6.0771005065061922e-11;  /* pi/2 - PIO2_HI */
static const double PI = 3.14159265358979311600e+00;

static double sin_poly(double r)
{
    double r2 = r * r;
    return r * (1.0 + r2 * (-1.0 / 6 + r2 * (1.0 / 120 + r2 * (-1.0 / 5040 + r2 * (1.0 / 362880
           + r2 * (-1.0 / 39916800 + r2 * (1.0 / 6227020800.0)))))));
}

static double cos_poly(double r)
{
    double r2 = r * r;
    return 1.0 + r2 * (-1.0 / 2 + r2 * (1.0 / 24 + r2 * (-1.0 / 720 + r2 * (1.0 / 40320 + r2 * (-1.0 / 3628800
           + r2 * (1.0 / 479001600 + r2 * (-1.0 / 87178291200.0)))))));
}

/* r = x - k pi/2 with the quadrant k mod 4 */
static double reduce(double x, int *quadrant)
{
    double k = floor(x / PIO2_HI + 0.5);
    *quadrant = (int)(k - 4.0 * floor(k / 4.0));
    return (x - k * PIO2_HI) - k * PIO2_LO;
}

float pl_sinf(float x)
{
    int q;
    double r;
    if (!(x > -1e9f && x < 1e9f))
        return (x - x) / (x - x);  /* NaN beyond the range */
    r = reduce(x, &q);
    return (float)(q == 0 ? sin_poly(r) : q == 1 ? cos_poly(r) : q == 2 ? -sin_poly(r) : -cos_poly(r));
}

float pl_cosf(float x)
{
    int q;
    double r;
    if (!(x > -1e9f && x < 1e9f))
        return (x - x) / (x - x);
    r = reduce(x, &q);
    return (float)(q == 0 ? cos_poly(r) : q == 1 ? -sin_poly(r) : q == 2 ? -cos_poly(r) : sin_poly(r));
}

/* atan(a) for 0 <= a <= 1 */
static double atan_unit(double a)
{
    double t = a / (1.0 + sqrt(1.0 + a * a)), t2, term, sum;
    int n;
    t = t / (1.0 + sqrt(1.0 + t * t));  /* atan(a) = 4 atan(t), t <= tan(pi/16) */
    t2 = t * t;
    term = t;
    sum = 0.0;
    for (n = 1; n <= 21; n += 2) {
        sum += term / n;
        term *= -t2;
    }
    return 4.0 * sum;
}

float pl_atan2f(float y, float x)
{
    double ay = fabs((double)y), ax = fabs((double)x), a;
    if (ax == 0.0 && ay == 0.0)
        a = 0.0;
    else
        a = ay <= ax ? atan_unit(ay / ax) : PI / 2 - atan_unit(ax / ay);
    if (x < 0.0f)
        a = PI - a;
    return (float)(y < 0.0f || (y == 0.0f && 1.0f / y < 0.0f) ? -a : a);
}
