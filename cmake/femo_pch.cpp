// The unit that compiles cmake/femo_pch.h into the precompiled header the stage targets reuse.
