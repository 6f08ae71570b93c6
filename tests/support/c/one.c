/* The smallest library of flexlab's cache (tests/test_cache.py): builds in a moment, says it is itself. */
int flexlab_one(void) { return 1; }
