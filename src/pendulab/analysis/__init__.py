"""Analysis of plants: linearization with exact derivatives (:mod:`.linearize`), controllability and
observability rank tests (:mod:`.lti`), and the region of attraction of a closed loop (:mod:`.roa`)."""
