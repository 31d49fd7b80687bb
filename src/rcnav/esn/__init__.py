"""Echo state networks: leaky tanh reservoirs, streamed least-squares readouts, resampling."""
