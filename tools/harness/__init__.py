"""The stages run in-process, shared by the tools and the tests (tests may import tools, tools
never import tests): ``acceptance`` (one dataset's stages with the embedded default's options),
``defaults`` (those typed options), ``training_check`` (the retrieval yardstick of trained
descriptors)."""
