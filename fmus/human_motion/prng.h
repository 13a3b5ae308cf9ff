/*
 * Per-instance pseudo-random numbers for the human-motion FMU.
 *
 * xoshiro256** (Blackman and Vigna, 2018) seeded through splitmix64, so one
 * 32-bit seed spreads over the 256-bit state.  The generator state is a plain
 * array inside the model state, so FMU snapshots (fmi2GetFMUstate) capture it
 * and two instances never share a stream.
 */
#ifndef HUMAN_MOTION_PRNG_H
#define HUMAN_MOTION_PRNG_H

#include <math.h>
#include <stdint.h>

typedef struct {
    uint64_t s[4];
} Prng;

static inline uint64_t prng_splitmix64(uint64_t *x) {
    uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static inline void prng_seed(Prng *p, int64_t seed) {
    uint64_t x = (uint64_t)seed;
    for (int i = 0; i < 4; i++) {
        p->s[i] = prng_splitmix64(&x);
    }
}

static inline uint64_t prng_rotl(uint64_t x, int k) {
    return (x << k) | (x >> (64 - k));
}

static inline uint64_t prng_next(Prng *p) {
    uint64_t *s = p->s;
    const uint64_t result = prng_rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = prng_rotl(s[3], 45);
    return result;
}

/* Uniform in [0, 1) with 53 random bits. */
static inline double prng_uniform(Prng *p) {
    return (double)(prng_next(p) >> 11) * 0x1.0p-53;
}

/* Standard normal by Box-Muller; always consumes two uniforms so that the
 * stream position depends only on how many variates were drawn. */
static inline double prng_gauss(Prng *p) {
    const double u1 = 1.0 - prng_uniform(p); /* (0, 1]: log() is finite */
    const double u2 = prng_uniform(p);
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

#endif
