// Linked only into the sanitizer build's Fast DDS processes (scripts/test --sanitize). Fast DDS
// 2.9.1 deletes its readers through a pointer whose static type is smaller than the object
// (RTPSReader's destructor, inside libfastrtps), which ASan reports as new-delete-type-mismatch
// although the library itself is not instrumented. These processes turn that one check off;
// every other check stays on, and no other process of the suite changes.
extern "C" const char* __asan_default_options() { return "new_delete_type_mismatch=0"; }
