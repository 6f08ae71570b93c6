/* Every library flexlab builds names itself: flexlab_library_key() returns the cache key the library was
   built under, a compiler definition (-DNATIVE_KEY="<key>", passed by flexlab/sim/cache.py, which adds
   this file to every library it builds: the drivers' and CasADi-only ones alike).  flexlab calls it right
   after loading a library and before anything else, and rebuilds a library that answers with another key
   (another flexlab library copied over this one, digest and all).  It tells a mix-up, not an attack: the
   ownership and mode checks of the cache folder are what keep another user's code out. */
#ifndef NATIVE_KEY
#error "compile with -DNATIVE_KEY=\"<cache key>\" (flexlab.sim.cache)"
#endif

__attribute__((visibility("default"))) const char *flexlab_library_key(void) { return NATIVE_KEY; }
