"""Problems for the planners: anything with a skeleton, a state pytree and a pure `step`."""
