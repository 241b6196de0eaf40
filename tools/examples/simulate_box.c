/* Example: embed decant's liquid simulator in a C program.
 *   cc simulate_box.c $(pkg-config --cflags --libs decant) -o simulate_box
 * Runs a small dam break for one second and prints the liquid's height each 0.1 s. */
#include <stdio.h>
#include <stdlib.h>

#include "decant.h"

int main(void) {
  decant_context* ctx = NULL;
  decant_simulator* sim = NULL;
  decant_box_params p;
  size_t n = 0, i;
  float* xyz;
  int k;
  if (decant_context_create(&ctx) != DECANT_OK) return 1;
  decant_box_params_default(&p);
  if (decant_simulator_create_box(ctx, &p, &sim) != DECANT_OK) {
    fprintf(stderr, "decant: %s\n", decant_last_error(ctx));
    decant_context_destroy(ctx);
    return 1;
  }
  decant_simulator_particle_count(sim, &n);
  xyz = (float*)malloc(3 * n * sizeof(float));
  for (k = 1; k <= 10; ++k) {
    float top = 0;
    if (decant_simulator_step(sim, 10) != DECANT_OK || decant_simulator_positions(sim, xyz, 3 * n) != DECANT_OK) {
      fprintf(stderr, "decant: %s\n", decant_last_error(ctx));
      break;
    }
    for (i = 0; i < n; ++i)
      if (xyz[3 * i + 2] > top) top = xyz[3 * i + 2];
    printf("t = %.1f s: %zu particles, highest at %.3f m\n", 0.1 * k, n, top);
  }
  free(xyz);
  decant_simulator_destroy(sim);
  decant_context_destroy(ctx);
  return 0;
}
