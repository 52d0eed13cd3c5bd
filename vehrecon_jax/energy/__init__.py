"""Energy terms of the paper's posterior (negative logs, lower is better) and their sum.

Every term has the signature ``term(state, obs, model, cfg) -> scalar``: pure, jittable with
``cfg`` static, float32, finite for every finite state. ``total.py`` combines them per variant.
"""
