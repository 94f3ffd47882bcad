/* placeholder, regenerated below */
