/* A library someone else plants in a compile cache (tests/test_cache.py).  Its constructor runs the moment
   the library is mapped, before any of its functions could be called, and writes the file named by
   $FLEXLAB_TEST_PLANTED: the proof that it ran.  Built with -DNATIVE_KEY="<key>", it even answers
   flexlab's identity question as the library it replaces would. */
#include <stdio.h>
#include <stdlib.h>

__attribute__((constructor)) static void planted(void) {
  const char *marker = getenv("FLEXLAB_TEST_PLANTED");
  FILE *f = marker ? fopen(marker, "w") : NULL;
  if (f) {
    fputs("the planted library ran\n", f);
    fclose(f);
  }
}

#ifdef NATIVE_KEY
__attribute__((visibility("default"))) const char *flexlab_library_key(void) { return NATIVE_KEY; }
#endif
