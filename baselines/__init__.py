"""Reference policies: the seed paper's navigation-function controller and a direct-to-goal floor."""
