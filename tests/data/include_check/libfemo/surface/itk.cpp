// Fixture: ITK outside io.
#include <itkImage.h>
