"""The composition root: the serial and the distributed driver over the same pieces, and the
``mpo`` command line. The only package that wires learner and scene workers together."""
