"""Mechanics core: DH kinematics (:mod:`.kinematics`), Euler–Lagrange models (:mod:`.lagrange`), closed
chains (:mod:`.constraints`), joint friction (:mod:`.friction`), code generation with a disk cache
(:mod:`.codegen`), the compiled model (:mod:`.compiled`) and SIMD sines (:mod:`.vecmath`); ``templates/``
holds the generic compiled code appended to every generated model."""
