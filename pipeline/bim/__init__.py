"""BIM exchange: IFC (and later USD and BCF) written through the maintained libraries' own APIs."""
