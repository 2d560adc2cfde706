/* admc: DAQP's allocations served from a static arena (no heap).
 *
 * Every DAQP source is compiled with `-include admc_arena.h`: malloc, calloc and free then
 * take memory from the arena of the controller being set up (admc_arena_use). DAQP allocates
 * only when a workspace is set up (once at initialisation, and again only after DAQP refused
 * the data); admc_dmc rewinds the arena before each set-up, so its size is bounded.
 * free() is a no-op. Part of admc (MIT); DAQP itself is MIT, see daqp/LICENSE.
 */
#ifndef ADMC_ARENA_H
#define ADMC_ARENA_H

#include <stddef.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    unsigned char *base;
    size_t size;
    size_t used;
    size_t failed; /* requests that did not fit (0 in a correct build) */
} admc_arena;

void admc_arena_use(admc_arena *arena);
void *admc_arena_malloc(size_t n);
void *admc_arena_calloc(size_t count, size_t n);
void admc_arena_free(void *p);

#ifndef ADMC_ARENA_IMPLEMENTATION
#define malloc(n) admc_arena_malloc(n)
#define calloc(c, n) admc_arena_calloc((c), (n))
#define free(p) admc_arena_free(p)
#endif

#endif
