"""Mechanics core: DH kinematics (:mod:`.kinematics`), Euler–Lagrange models (:mod:`.lagrange`), kinematic
trees by the recursive algorithms as straight-line code (:mod:`.recursive`), closed chains
(:mod:`.constraints`), joint friction (:mod:`.friction`), code generation with a disk cache (:mod:`.codegen`)
and the progress of a long derivation (:mod:`.progress`), the compiled model (:mod:`.compiled`), SIMD sines
(:mod:`.vecmath`) and the compile flags of hot-path functions (:mod:`.jitflags`); ``templates/`` holds the
generic compiled code appended to every generated model, and :mod:`.generated` declares the names generated
code defines, which the templates and the loop's kernels are written against."""
