"""The control core: estimator, laws, allocation, supervisor and the tick (controller).
Pure computation on values already received; never imports the simulator or the runtime."""
