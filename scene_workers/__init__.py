"""Scene workers: one scene each, acting with the newest actors and streaming finished
episodes to the learner over gRPC (``client``), in a Ray actor (``actor``) or as a plain
process outside Ray (``standalone``). They import only ``learner.contract`` of the learner."""
