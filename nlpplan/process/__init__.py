"""Process models: milling forces (model and identification) and bonnet polishing geometry."""
