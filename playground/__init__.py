"""The browser playground (viser): turns clicks and sliders into goals, draws plans and rollouts.

It holds no planning math: everything it does goes through `dog_core`. Built in issue 5.
"""
