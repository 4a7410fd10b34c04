"""Identification from test data: DC-motor resistance and torque constant from bench tests (:mod:`.motor`),
excitation signals (:mod:`.excitation`), and joint friction from a recorded run through the sliding-mode
observer (:mod:`.friction`)."""
