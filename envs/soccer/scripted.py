def make_scripted(agent, **kwargs):
    raise NotImplementedError
