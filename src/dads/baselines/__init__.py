"""The paper's baselines, built on the same SAC, collection, replay, trainer loop and run
directory as DADS: ``diayn`` (DIAYN's skill discriminator, ``dads train --algorithm diayn``) and
``hierarchical`` (a meta-controller over a run's frozen skills, ``dads hierarchical``)."""
