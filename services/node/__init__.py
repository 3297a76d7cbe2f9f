"""The vehicle service: a pure brain (:mod:`services.node.brain`) and its Zenoh shell."""
