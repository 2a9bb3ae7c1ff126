"""
Generate goals and preview them
===============================

Draw a few goals of each family and show them side by side.
"""

# %%
print("hi")
