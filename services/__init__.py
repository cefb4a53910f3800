"""The processes of the service graph. Each is thin: options, subscriptions and a loop around `shared/` code."""
