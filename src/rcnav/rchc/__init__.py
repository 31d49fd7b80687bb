"""RC-HC: the module configuration, the two-module model and its closed-loop controller."""
